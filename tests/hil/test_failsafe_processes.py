"""Drive-side fail-safe with the plant and the controller as two processes: ``kill -9`` of the
controller, or a hang of its loop, must bring every drive to its quick stop, the drum to rest
and braked, within the drives' RPDO deadline or heartbeat consumer time plus a stated bound,
with no cable slack or over T_max while the payload swings on the held cables.

Three cases: ``kill`` (the rig's settings: the RPDO deadline, 100 ms, trips first, EMCY
0x8250); ``kill-heartbeat`` (the RPDO deadline set to 60 s, so the heartbeat consumer alone
trips, EMCY 0x8130, after 300 ms); ``hang`` (the loop stops, the process and its heartbeat
live on: the RPDO deadline trips).

The scenario is ``free-swing`` (still ship, the payload released from a swing). Braked drums
hold the cable lengths; the test asserts that no cable goes over t_max afterwards. They do not
keep every cable taut: a cable cannot push, and 15 N of pretension on EA = 20 kN is 0.75 mm of
stretch, so a payload that still swings by a millimetre unloads one cable at times. Measured:
a cable at 0 N within about 1 s of the stop in all three cases here, and with ``table4-5deg``
(5 deg roll and pitch) cable 2 slack from the next positive roll on, as there before the
controller engages; peaks 117 N and 65 N. The figures are printed, not asserted: keeping the
cables taut without the controller would need a drive-side tension hold, not a brake.

The two processes share python-can's ``udp_multicast`` bus (an interface-local IPv6 group,
which never leaves the host, and a port of their own per test), so this runs without kernel
CAN. The plant (``ppcdm plant
--clocking realtime``) prints each drive's CiA 402 transitions with their monotonic wall time
(``CLOCK_MONOTONIC``, the same clock in every process on the host), which is compared with the
moment of the kill.

Run alone: ``.venv/bin/python -m pytest -m hil -s tests/hil/test_failsafe_processes.py``.
"""

from __future__ import annotations

import os
import random
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from hal.canopen import profile as p
from ppcdm_ctrl.model.params import load_rig
from sim_plant.devices.emulated_rig import SUPERVISE_PERIOD_S
from sim_plant.observe import TRUTH_INDEX
from sim_plant.scenario import load_scenario

pytestmark = pytest.mark.hil

ROOT = Path(__file__).resolve().parents[2]
RIG = load_rig(ROOT / "config" / "rig.yaml")
LIM = RIG.controller.limits
CONSUMER_S = p.MASTER_HEARTBEAT_CONSUMER_MS / 1000.0
HB_PERIOD_S = p.MASTER_HEARTBEAT_PERIOD_MS / 1000.0
TICK_S = 1.0 / RIG.controller.rate_hz
RPDO_TIMEOUT_S = max(p.RPDO_TIMEOUT_PERIODS * TICK_S, 2 * LIM.stale_after_s)  # as from_rig
# A drive trips at its first supervision cycle more than the timeout after the last frame it
# received (heartbeat; RPDO taking effect at its SYNC), which left the controller at most one
# period (heartbeat period; tick) before the kill or hang (one may be in flight: loopback
# latency, well under a millisecond). So
#   timeout - period <= reaction <= timeout + SUPERVISE_PERIOD_S + SCHEDULING_S
# where the reaction counts from the kill, or from the last restart of the deadlines after it
# (the plant process stalled for STALL_S: a frame may have been queued; printed by the plant).
# SCHEDULING_S allows for the plant process's threads waking late on a shared 2-core host.
SCHEDULING_S = 0.1
CASES = {  # case: (RPDO deadline written, EMCY expected, timeout, period)
    "kill": (RPDO_TIMEOUT_S, p.EMCY_RPDO_TIMEOUT, RPDO_TIMEOUT_S, TICK_S),
    "kill-heartbeat": (60.0, p.EMCY_HEARTBEAT_ERROR, CONSUMER_S, HB_PERIOD_S),
    "hang": (RPDO_TIMEOUT_S, p.EMCY_RPDO_TIMEOUT, RPDO_TIMEOUT_S, TICK_S),
}
# from QUICK STOP ACTIVE to SWITCH ON DISABLED: the ramp from the cable speed at the trip
# (|v| <= max_cable_speed) at max_cable_accel, plus the plant's physics chunks and scheduling
RAMP_S = LIM.max_cable_speed_m_s / LIM.max_cable_accel_m_s2 + SCHEDULING_S
ACTIVE_BEFORE_KILL_S = 1.5
AFTER_S = 3.0  # the plant runs this long after the kill: the payload swings on held cables
RESTART = re.compile(r"supervision restarted at monotonic ([0-9.]+) s")
TRANSITION = re.compile(
    r"drive (\d+) -> ([A-Z ]+) at monotonic ([0-9.]+) s, plant t=([0-9.]+) s \((.*)\)"
)


class Lines:
    """A process's stderr lines, collected by a thread."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._read, args=(proc,), daemon=True)
        self._thread.start()

    def _read(self, proc: subprocess.Popen) -> None:
        for line in proc.stderr:
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, pattern: str, proc: subprocess.Popen, timeout: float) -> re.Match:
        deadline = time.monotonic() + timeout
        while True:
            for line in list(self.lines):
                hit = re.search(pattern, line)
                if hit:
                    return hit
            assert proc.poll() is None, f"exited {proc.returncode}:\n" + self.text()
            assert time.monotonic() < deadline, f"no {pattern!r} in:\n" + self.text()
            time.sleep(0.02)

    def text(self) -> str:
        return "\n".join(self.lines[-60:])


def _scenario_file(tmp_path: Path) -> Path:
    data = load_scenario("free-swing").model_dump(mode="json")
    # a still ship and a payload swinging 1-2 deg when the controller engages: enough to keep
    # swinging after the kill; the shipped 5/10 deg of free-swing is more than the pretension
    # ramp engages into without slackening a cable (measured: cable 3 at -0.5..0.5 N at its end)
    data.update(name="failsafe", duration_s=120.0, initial={"theta_x_deg": 1.0, "theta_y_deg": 2.0})
    path = tmp_path / "failsafe.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("case", list(CASES))
def test_controller_killed_or_hung_quick_stops_every_drive(case: str, tmp_path: Path) -> None:
    rpdo_timeout_s, emcy, timeout_s, period_s = CASES[case]
    low_s, high_s = timeout_s - period_s - 0.005, timeout_s + SUPERVISE_PERIOD_S + SCHEDULING_S
    hang_file = tmp_path / "hang"
    # an interface-local IPv6 group (never leaves the host) and a port of this test's own
    group = f"ff11::{random.randint(1, 0xFFFE):x}"
    port = random.randint(20000, 60000)
    bus = f"udp_multicast:[{group}]:{port}"
    env = dict(os.environ)
    truth = tmp_path / "truth.npy"
    plant = subprocess.Popen(
        [sys.executable, "-m", "ppcdm_ctrl.cli", "plant", "--scenario",
         str(_scenario_file(tmp_path)), "--bus", bus, "--clocking", "realtime",
         "--record", str(truth)],
        cwd=ROOT, env=env, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    plant_err = Lines(plant)
    ctl = None
    try:
        plant_err.wait_for(r"ppcdm plant: failsafe", plant, 240.0)
        ctl = subprocess.Popen(
            [sys.executable, str(ROOT / "tests" / "hil" / "failsafe_controller.py"), group,
             str(port), "600", str(rpdo_timeout_s), str(hang_file)],
            cwd=ROOT, env=env, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        ctl_err = Lines(ctl)
        ctl_err.wait_for(r"controller: state ACTIVE", ctl, 120.0)
        time.sleep(ACTIVE_BEFORE_KILL_S)
        print(ctl_err.text())  # ACTIVE, or SAFE's constant torque on a starved host: both pull
        if case == "hang":
            hang_file.touch()
            t_kill = float(ctl_err.wait_for(r"controller: hung at monotonic ([0-9.]+)", ctl, 5)[1])
        else:
            t_kill = time.monotonic()
            os.kill(ctl.pid, signal.SIGKILL)
            ctl.wait(10.0)
        for nid in p.DRIVE_IDS:
            plant_err.wait_for(rf"drive {nid} -> SWITCH ON DISABLED at", plant, 5.0)
        time.sleep(AFTER_S)
    finally:
        if ctl is not None and ctl.poll() is None:
            ctl.kill()
        plant.send_signal(signal.SIGTERM)
        plant.wait(timeout=60)
    assert plant.returncode == 0, plant_err.text()

    restarts = [float(m[1]) for m in map(RESTART.search, plant_err.lines) if m]
    events = [TRANSITION.search(line) for line in plant_err.lines]
    events = [(int(m[1]), m[2], float(m[3]), float(m[4]), m[5]) for m in events if m]
    report = []
    plant_t_kill = []
    for nid in p.DRIVE_IDS:
        mine = [e for e in events if e[0] == nid]
        before = [e for e in mine if e[2] < t_kill]
        after = [e for e in mine if e[2] >= t_kill]
        assert before and before[-1][1] == "OPERATION ENABLED", mine  # pulling at the kill
        assert [e[1] for e in after] == ["QUICK STOP ACTIVE", "SWITCH ON DISABLED"], mine
        qsa, sod = after
        assert qsa[4].startswith(f"EMCY 0x{emcy:04X}: abort connection option 3"), qsa
        assert sod[4] == "quick stop: drum at rest", sod
        reaction, ramp = qsa[2] - t_kill, sod[2] - qsa[2]
        start = max([t_kill] + [w for w in restarts if w < qsa[2]])
        report.append(
            f"{case}: drive {nid}: QUICK STOP ACTIVE (EMCY 0x{emcy:04X}) {1e3 * reaction:.1f} ms "
            f"after, {1e3 * (qsa[2] - start):.1f} ms after the last restart (bounds "
            f"{1e3 * low_s:.0f}..{1e3 * high_s:.0f}), SWITCH ON DISABLED {1e3 * ramp:.1f} ms "
            f"later (bound {1e3 * RAMP_S:.0f})"
        )
        assert low_s <= reaction, report[-1]
        assert qsa[2] - start <= high_s, report[-1]
        assert 0.0 <= ramp <= RAMP_S, report[-1]
        plant_t_kill.append(qsa[3] - reaction)  # the kill on the plant's clock
    print("\n".join(report))

    # the payload keeps swinging, the braked cables hold their length: no slack, no overload
    record = np.load(truth)
    t = record[:, 0]
    t_kill_plant = min(plant_t_kill)
    after = record[t >= t_kill_plant]
    assert after[-1, 0] - t_kill_plant >= AFTER_S, (after[-1, 0], t_kill_plant)
    tensions = after[:, [TRUTH_INDEX[f"T{i}_N"] for i in (1, 2, 3)]]
    swing = np.degrees(after[:, [TRUTH_INDEX["theta_x_rad"], TRUTH_INDEX["theta_y_rad"]]])
    slack = (tensions <= 0.0).mean(axis=0)
    print(
        f"after the kill ({after[-1, 0] - t_kill_plant:.1f} s): tensions "
        f"{tensions.min(axis=0).round(1)}..{tensions.max(axis=0).round(1)} N (t_max "
        f"{LIM.t_max_n:g}); share of time slack per cable {slack.round(2)}; swing p-p "
        f"{np.ptp(swing, axis=0).round(2)} deg"
    )
    assert tensions.max() <= LIM.t_max_n
