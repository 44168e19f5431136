"""The controller as a process of its own, for ``test_failsafe_processes.py``: the CAN backend on
python-can's ``udp_multicast`` bus, configured and activated, then the controller's tick (read,
tick, write) at the rig's rate on the monotonic clock until it is killed.

    python tests/hil/failsafe_controller.py GROUP PORT SECONDS RPDO_TIMEOUT_S HANG_FILE

Prints (stderr, flushed) ``controller: drives enabled`` after ``activate()``, and
``controller: state NAME at monotonic T`` at every change of the supervisor's state. Once the
file HANG_FILE exists the loop hangs (sleeps for good, printing ``controller: hung at monotonic
T``) while the process and its heartbeat thread live on. RPDO_TIMEOUT_S is the drives' RPDO
deadline the backend writes. Exits 0 after SECONDS (a test kills it long before), 1 on a HAL
error.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from hal.canopen.backend import CanBackend
from hal.canopen.udp_bus import open_udp_multicast
from hal.errors import HalError
from hal.types import SensorSnapshot
from ppcdm_ctrl.control.controller import Controller
from ppcdm_ctrl.model.params import load_rig

ROOT = Path(__file__).resolve().parents[2]


def main(argv: list[str]) -> int:
    group, port, seconds = argv[0], int(argv[1]), float(argv[2])
    rpdo_timeout_s, hang_file = float(argv[3]), Path(argv[4])
    rig = load_rig(ROOT / "config" / "rig.yaml")
    bus = open_udp_multicast(group, port)
    backend = CanBackend.from_rig(rig, bus=bus, rpdo_timeout_s=rpdo_timeout_s)
    try:
        backend.configure()
        backend.activate()
    except HalError as exc:
        print(f"controller: {exc}", file=sys.stderr, flush=True)
        return 1
    print("controller: drives enabled", file=sys.stderr, flush=True)
    controller = Controller(rig, rig.controller.law)
    snap = SensorSnapshot()
    period = 1.0 / rig.controller.rate_hz
    start = time.monotonic()
    controller.start(0.0)
    state = None
    k = 0
    while k * period < seconds:
        now = k * period
        backend.read(now, snap)
        cmd = controller.tick(now, period, snap)
        backend.write(now, cmd)
        if controller.supervisor.state != state:
            state = controller.supervisor.state
            cause = controller.supervisor.transitions[-1].cause
            print(
                f"controller: state {state.name} at monotonic {time.monotonic():.6f} ({cause})",
                file=sys.stderr,
                flush=True,
            )
        k += 1
        if k % 20 == 0 and hang_file.exists():
            print(f"controller: hung at monotonic {time.monotonic():.6f}", file=sys.stderr)
            sys.stderr.flush()
            while True:
                time.sleep(60.0)
        wait = start + k * period - time.monotonic()
        if wait > 0:
            time.sleep(wait)
    backend.deactivate()
    backend.close()
    bus.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
