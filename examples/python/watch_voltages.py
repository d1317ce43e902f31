"""Print the segment voltages of a running `crawler run --open`.

    python3 examples/python/watch_voltages.py RUN_ID [--every K] [--rows N]

Prints `row t V_1 ... V_N` for every K-th row of the state stream until the run ends (its
publisher leaves) or N rows were printed. Numbers are printed with repr(), so they read
back to the bits the run computed.
"""

import argparse
import sys
import time

import iceoryx2 as iox

import crawler_open


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", help="the run id (`crawler run --open --run-id ID`)")
    p.add_argument("--every", type=int, default=1, help="print every K-th row")
    p.add_argument("--rows", type=int, default=0, help="stop after N rows (0: at the end)")
    p.add_argument("--timeout", type=float, default=30.0, help="seconds to wait for the run")
    a = p.parse_args()

    node = crawler_open.node(a.run)
    service = crawler_open.state_service(node, a.run, a.timeout)
    subscriber = service.subscriber_builder().create()
    printed = 0
    seen_publisher = False
    while True:
        sample = subscriber.receive()
        if sample is None:
            publishers = service.dynamic_config.number_of_publishers
            seen_publisher = seen_publisher or publishers > 0
            if seen_publisher and publishers == 0 and not subscriber.has_samples():
                break  # the run has ended and everything it sent was read
            time.sleep(0.002)
            continue
        header = sample.user_header().contents
        row = sample.payload()
        n = header.segments
        if header.row % a.every == 0:
            voltages = [row[3 + 2 * n + i] for i in range(n)]
            print(header.row, repr(header.t), *map(repr, voltages), flush=True)
            printed += 1
        sample.delete()
        if a.rows and printed >= a.rows:
            break
    return 0


if __name__ == "__main__":
    sys.exit(main())
