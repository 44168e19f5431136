"""SocketCAN tier: the emulated rig and the controller daemon as two processes on vcan0.

Runs where the kernel has vcan (a rig computer, most desktops: ``modprobe vcan``), or inside the
guest of ``../shared/tools/vcan-guest`` on machines without it (``.ci/run`` does that):

    ../shared/tools/vcan-guest uml .venv/bin/python -m pytest -m vcan -p no:cacheprovider tests/hil

Without a vcan0 interface the test fails with a message (it is never silently skipped). The
guest's CPU is a share of a shared host's: a run that failed on a timing cause while its own
loop measured that it could not keep its rate is printed, warned of and run again (at most
MAX_ATTEMPTS runs in all).
"""

from __future__ import annotations

import copy
import os
import re
import signal
import subprocess
import sys
import threading
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import yaml
from loop_timing import LoopFigures, starved
from shipped_config import REPO

from ppcdm_ctrl.model.params import Rig, load_rig
from ppcdm_ctrl.recording.writer import read_recording
from sim_plant.metrics import compute_metrics
from sim_plant.observe import TRUTH_INDEX
from sim_plant.run import run_scenario
from sim_plant.scenario import load_scenario

SCENARIO = "table4-5deg"
RUN_S = 6.0
RATE_HZ = 50.0
MAX_ATTEMPTS = 3

pytestmark = pytest.mark.vcan


def _vcan_present() -> bool:
    return Path("/sys/class/net/vcan0").exists()


def _config(tmp_path: Path, data: dict) -> Path:
    """*data* (config/rig.yaml as a dict) made this tier's config, written to *tmp_path*."""
    data = copy.deepcopy(data)
    data["hal"] = {
        "backend": "can",
        "bus": {"interface": "socketcan", "channel": "vcan0", "bitrate": 1_000_000},
        "node_timeout_s": 5.0,
        "heartbeat_timeout_s": 1.0,
    }
    data["daemon"].update(
        record_dir=str(tmp_path / "rec"),
        status_socket=str(tmp_path / "status.sock"),
        duration_s=RUN_S,
        autostart=True,  # the rig file waits for `ppcdm arm`; this tier runs the loop at once
        # the vcan guest has one CPU: a SCHED_FIFO controller there starves the plant process
        # (its heartbeats came 0.25 s apart even idle), which is not what this tier tests
        realtime={"enabled": False, "priority": 80, "cpu": None},
        can_log=False,  # text-formatting every frame costs the one guest CPU ~40 % (measured)
    )
    # The guest's one CPU is a share of a busy host's: wake-ups came 13 ms late at p99 at
    # 200 Hz, and a CI run at 100 Hz stalled 0.4 s (stale angles, a drive heartbeat 409 ms old).
    # So this tier runs the loop at 50 Hz with staleness and heartbeat limits of 0.5 s and 1 s;
    # it tests the two processes on SocketCAN, the timing figures come from bench_hil_timing.py
    data["controller"]["rate_hz"] = RATE_HZ
    data["controller"]["limits"]["stale_after_s"] = 0.5
    path = tmp_path / "vcan.yaml"
    path.write_text(yaml.safe_dump(data))
    load_rig(path)  # the file the daemon gets is valid
    return path


@dataclass
class Attempt:
    """One run of the plant and the controller daemon, with what each printed."""

    directory: Path
    ctl: subprocess.CompletedProcess
    plant_returncode: int
    plant_err: str

    @property
    def log(self) -> str:
        return self.ctl.stderr

    def failed(self) -> bool:
        """The daemon exited non-zero or went to FAULT once the drives were enabled."""
        after = self.log.split("drives enabled", 1)[-1]
        return self.ctl.returncode != 0 or "FAULT" in after

    def first_fault(self) -> str:
        """The cause of the first transition into HOLD or FAULT, or ''."""
        hit = re.search(r"transition [0-9.]+ s \w+ -> (?:HOLD|FAULT): (.*)", self.log)
        return hit.group(1) if hit else ""

    def loop_figures(self) -> LoopFigures | None:
        """The daemon's closing loop line, if it got that far."""
        if "loop: " not in self.log:
            return None
        return LoopFigures.from_log(self.log, RATE_HZ)

    def starved(self) -> bool:
        """The run failed because the guest could not give the loop its CPU in time, as the
        daemon measured it (loop_timing.starved: the first fault has a timing cause - stale
        data, a lost heartbeat, or a cable the late commands let go slack, as on a rig whose
        computer stalled - and >= 5 % of the control cycles were skipped). (The daemon's tick
        time cannot tell a slow tick from a starved one here: on the guest's one CPU it
        includes the plant process's turn, p50 1.0 to 8.3 ms in passing runs, measured.)"""
        figures = self.loop_figures()
        if not self.failed() or figures is None:
            return False
        return starved(figures, self.first_fault())

    def summary(self) -> str:
        loop = re.search(r"loop: .*", self.log)
        cause = self.first_fault() or "no fault"
        return f"{self.directory.name}: {cause}; {loop.group(0) if loop else 'no loop line'}"


def _attempt(directory: Path, env: dict[str, str], rig_yaml: dict) -> Attempt:
    """Start the plant on vcan0, run the daemon against it for RUN_S, stop the plant."""
    directory.mkdir()
    plant = subprocess.Popen(
        [sys.executable, "-m", "ppcdm_ctrl.cli", "plant", "--scenario", SCENARIO,
         "--bus", "socketcan:vcan0", "--clocking", "sync-wall", "--rate", str(RATE_HZ),
         "--record", str(directory / "truth.npy")],
        cwd=REPO, env=env, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(plant.stderr), daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + 240.0  # the first start compiles the physics kernels
        while not any("ppcdm plant:" in line for line in lines):
            assert plant.poll() is None, "".join(lines)
            assert time.monotonic() < deadline, "the plant did not start: " + "".join(lines)
            time.sleep(0.1)
        config = _config(directory, rig_yaml)
        ctl = subprocess.run(
            [sys.executable, "-m", "ppcdm_ctrl.cli", "run", "--config", str(config)],
            cwd=REPO, env=env, capture_output=True, text=True, timeout=300,
        )  # fmt: skip
    finally:
        plant.send_signal(signal.SIGTERM)
        plant.wait(timeout=60)
        reader.join(10.0)
    return Attempt(directory, ctl, plant.returncode, "".join(lines))


def test_plant_and_controller_as_two_processes_on_vcan0(
    tmp_path: Path, rig: Rig, rig_yaml: dict
) -> None:
    """The run must complete ACTIVE without a fault. The guest shares a busy host's CPU, so a
    run that failed on a timing cause while the daemon measured starvation (Attempt.starved;
    printed and warned) is run again, at most MAX_ATTEMPTS runs in all; any other failure
    fails at once, and only the last run is judged, in full."""
    assert _vcan_present(), "no vcan0: run this tier where the kernel has vcan, or via vcan-guest"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    attempts: list[Attempt] = []
    while True:
        attempts.append(_attempt(tmp_path / f"attempt-{len(attempts) + 1}", env, rig_yaml))
        a = attempts[-1]
        print(a.summary())
        if not a.starved() or len(attempts) == MAX_ATTEMPTS:
            break
        # in the warnings summary, so that a pass after a rerun is seen in CI's log too
        warnings.warn(f"vcan tier: run again after a starved run: {a.summary()}", stacklevel=1)
    history = "\n".join(x.summary() for x in attempts)
    ctl, plant_err, tmp_path = a.ctl, a.plant_err, a.directory
    truth_file = tmp_path / "truth.npy"
    assert ctl.returncode == 0, (
        history + "\n" + ctl.stderr[-3000:] + "\n--- plant:\n" + plant_err[-1500:]
    )
    assert a.plant_returncode == 0, plant_err[-3000:]
    log = ctl.stderr
    assert "PRETENSION -> ACTIVE" in log and "STOPPING -> IDLE" in log, log[-3000:]
    assert "FAULT" not in log.split("drives enabled", 1)[1], log[-3000:]

    # the plant's truth: the swing is far below the open-loop run's over the same time
    record = np.load(truth_file)
    # the ACTIVE window from the daemon's log (the plant's clock follows the SYNCs)
    t_active = float(re.search(r"transition ([0-9.]+) s PRETENSION -> ACTIVE", log).group(1))
    t_stop = float(re.search(r"transition ([0-9.]+) s ACTIVE -> STOPPING", log).group(1))
    t_end = min(record[-1, 0], t_stop)
    window = record[(record[:, 0] >= t_active + 0.5) & (record[:, 0] <= t_end)]
    assert len(window) > 1000, (t_active, t_stop, record[-1, 0])
    controlled = compute_metrics(window, rig.weight_n, True)
    scenario = load_scenario(SCENARIO).model_copy(update={"duration_s": float(t_end)})
    base = run_scenario(rig, scenario).record
    open_loop = compute_metrics(base[base[:, 0] >= t_active + 0.5], rig.weight_n, False)
    # The guest's one CPU and coarse timer make this loop noisier than a rig's: at 50 Hz hold
    # left 0.14 of 15.6 deg p-p on a quiet host and 0.57 with two busy processes beside the
    # guest (measured; at 100 Hz it was 5.3 of 15.4). The lockstep HIL tier carries the
    # quality figures; the bound here only says the loop closed through both processes.
    print("swing p-p controlled / open loop:", {
        axis: f"{controlled[axis]:.2f} / {open_loop[axis]:.2f} deg"
        for axis in ("theta_x_pp_deg", "theta_y_pp_deg")
    })  # fmt: skip
    for axis in ("theta_x_pp_deg", "theta_y_pp_deg"):
        assert controlled[axis] < 0.5 * open_loop[axis], (axis, controlled, open_loop)
    tensions = window[:, [TRUTH_INDEX[f"T{i}_N"] for i in (1, 2, 3)]]
    assert tensions.min() > 0.0
    assert tensions.max() <= rig.controller.limits.t_max_n

    # the recording and the raw CAN log are there and readable
    recordings = sorted((tmp_path / "rec").glob("ticks-*.arrows"))
    assert recordings, list((tmp_path / "rec").iterdir())
    table = read_recording(recordings[0])
    assert table.num_rows > 0.5 * RUN_S * RATE_HZ
