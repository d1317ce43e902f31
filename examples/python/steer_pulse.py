"""Steer a running `crawler run --open` with a current pulse.

    python3 examples/python/steer_pulse.py RUN_ID --segment 1 --current -0.8 \
        --duration 5 [--after 20]

Reads the state stream until the run has reached time `--after`, then sends one input: a
pulse of `--current` into `--segment` lasting `--duration` time units, stamped a margin
after the earliest step the run accepts (the run moves on while the input travels). Prints
the input it sent as `sent step steps segment current`. Extra `--raw STEP,STEPS,SEG,CUR`
inputs are sent as given (to see the run refuse malformed ones).
"""

import argparse
import math
import sys
import time

import crawler_open


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", help="the run id (`crawler run --open --run-id ID`)")
    p.add_argument("--segment", type=int, default=1)
    p.add_argument("--current", type=float, default=-0.8)
    p.add_argument("--duration", type=float, default=5.0, help="time units")
    p.add_argument("--after", type=float, default=0.0, help="send once the run passed t")
    p.add_argument("--margin", type=float, default=20.0,
                   help="time units after the earliest step accepted")
    p.add_argument("--raw", action="append", default=[], metavar="STEP,STEPS,SEG,CUR")
    p.add_argument("--timeout", type=float, default=30.0, help="seconds to wait for the run")
    a = p.parse_args()

    node = crawler_open.node(a.run)
    state = crawler_open.state_service(node, a.run, a.timeout)
    subscriber = state.subscriber_builder().create()
    inputs = crawler_open.input_service(node, a.run, a.timeout)
    publisher = inputs.publisher_builder().create()

    deadline = time.monotonic() + a.timeout
    header = None
    while header is None or header.t < a.after:
        sample = subscriber.receive()
        if sample is None:
            if time.monotonic() > deadline:
                print("the run sent no state in time", file=sys.stderr)
                return 1
            time.sleep(0.001)
            continue
        # Read on to the newest row: a reader that joins late gets older ones first.
        while sample is not None:
            header = crawler_open.StateHeader.from_buffer_copy(sample.user_header().contents)
            sample.delete()
            sample = subscriber.receive()

    for raw in a.raw:
        step, steps, segment, current = raw.split(",")
        publisher.send_copy(crawler_open.ExternalInput(
            int(step), int(steps), int(segment), float(current)))
        print("sent-raw", step, steps, segment, current, flush=True)

    step = header.earliest_step + math.ceil(a.margin / header.h)
    steps = max(1, round(a.duration / header.h))
    publisher.send_copy(crawler_open.ExternalInput(step, steps, a.segment, a.current))
    print("sent", step, steps, a.segment, repr(a.current), flush=True)
    # Stay until the coordinator has taken the inputs (it reads them every pass).
    time.sleep(0.2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
