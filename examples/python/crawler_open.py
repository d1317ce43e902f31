"""Join a `crawler run --open` from Python, with iceoryx2's own package (PyPI `iceoryx2`
0.10).

The run's services (docs/interface.md, "The open interface"):

- `crawler/<run>/state/0`: one message per trajectory row, a slice of f64 (the columns of
  trajectory.csv: t, x_0..x_N, v_0..v_N, V_1..V_N) with the user header `StateHeader`;
- `crawler/<run>/input/0`: `ExternalInput` messages, current pulses stamped with the
  communication step at which they start.

A program joins the run's iceoryx2 domain with the built-in default config and the file
prefix `crawler.<run>.`.
"""

import ctypes
import time

import iceoryx2 as iox


class StateHeader(ctypes.Structure):
    """The header of a row of the state stream (48 bytes)."""

    _fields_ = [
        ("row", ctypes.c_uint64),  # offset 0: index of the row in trajectory.csv
        ("t", ctypes.c_double),  # 8: its time
        ("segments", ctypes.c_uint64),  # 16: N
        ("earliest_step", ctypes.c_uint64),  # 24: earliest step an input can have now
        ("steps", ctypes.c_uint64),  # 32: the run's communication steps
        ("h", ctypes.c_double),  # 40: the communication step
    ]

    @staticmethod
    def type_name() -> str:
        return "crawler::StateHeader"


class ExternalInput(ctypes.Structure):
    """A current pulse: `current` into `segment` for `steps` steps from step `step` on."""

    _fields_ = [
        ("step", ctypes.c_uint64),  # offset 0
        ("steps", ctypes.c_uint64),  # 8
        ("segment", ctypes.c_uint64),  # 16
        ("current", ctypes.c_double),  # 24
    ]

    @staticmethod
    def type_name() -> str:
        return "crawler::ExternalInput"


def node(run: str) -> "iox.Node":
    """A node in the domain of run `run`."""
    iox.set_log_level_from_env_or(iox.LogLevel.Warn)
    config = iox.config.default()
    config.global_cfg.prefix = iox.FileName.new(f"crawler.{run}.")
    return iox.NodeBuilder.new().config(config).create(iox.ServiceType.Ipc)


def open_service(n: "iox.Node", name: str, build, timeout: float):
    """Open the run's service `name` (`build(service_builder)` gives its type), waiting up
    to `timeout` seconds for the run to create it."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            return build(n.service_builder(iox.ServiceName.new(name))).open()
        except Exception:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.02)


def state_service(n: "iox.Node", run: str, timeout: float = 30.0):
    """The run's state stream."""
    return open_service(
        n,
        f"crawler/{run}/state/0",
        lambda b: b.publish_subscribe(iox.Slice[ctypes.c_double]).user_header(StateHeader),
        timeout,
    )


def input_service(n: "iox.Node", run: str, timeout: float = 30.0):
    """The run's input service."""
    return open_service(
        n,
        f"crawler/{run}/input/0",
        lambda b: b.publish_subscribe(ExternalInput),
        timeout,
    )
