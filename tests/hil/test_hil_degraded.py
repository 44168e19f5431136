"""A lost winch through the bus: the emulated drive raises an emergency (its brake holds the
drum) and the controller, with ``controller.supervisor.on_drive_loss: degraded``, goes FAULT
then DEGRADED naming the drive, keeps the two healthy cables within their limits and damps the
swing better than SAFE; with the default ``safe`` the same fault ends in SAFE.

Run alone: ``.venv/bin/python -m pytest -m hil tests/hil/test_hil_degraded.py``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ppcdm_ctrl.control.supervisor import State
from ppcdm_ctrl.model.params import Rig, load_rig
from ppcdm_ctrl.tools.hil import run_hil
from ppcdm_ctrl.tools.offline import ClosedLoopRun
from sim_plant.observe import TRUTH_INDEX as IX
from sim_plant.scenario import DeviceFault, load_scenario

pytestmark = pytest.mark.hil

RIG_FILE = Path(__file__).resolve().parents[2] / "config" / "rig.yaml"
EMCY_CODE = 0x2310  # the emulated drive's default: overcurrent
NODE = 2  # the drive of cable II on config/bus/scale_rig.yaml
LOSS_AT_S = 2.0
RUN_S = 7.0
T_COLS = [IX["T1_N"], IX["T2_N"], IX["T3_N"]]
ANTI_SWING_MARGIN_N = 5.0  # the slack threshold plus this (docs/control.md, "Slack margins")


def _run(mode: str) -> tuple[ClosedLoopRun, Rig]:
    data = load_rig(RIG_FILE).model_dump()
    data["controller"]["supervisor"]["on_drive_loss"] = mode
    # the shipped config otherwise (slack guard on, its target slew limit): docs/control.md
    rig = Rig.model_validate(data)
    fault = DeviceFault(kind="emergency", node=NODE, start_s=LOSS_AT_S)
    scenario = load_scenario("table4-10deg").model_copy(
        update={"duration_s": RUN_S, "device_faults": [fault]}
    )
    return run_hil(rig, scenario, "hold"), rig


def _swing_rms_deg(run: ClosedLoopRun) -> float:
    rec = run.record[run.record[:, IX["t_s"]] >= LOSS_AT_S + 1.0]
    tx, ty = rec[:, IX["theta_x_rad"]], rec[:, IX["theta_y_rad"]]
    return math.degrees(float(np.sqrt(np.mean(tx**2 + ty**2))))


def test_drive_emergency_through_the_bus_degraded_vs_safe() -> None:
    safe, _ = _run("safe")
    run, rig = _run("degraded")
    assert safe.controller.supervisor.state == State.SAFE
    sup = run.controller.supervisor
    assert sup.state == State.DEGRADED, [t.cause for t in run.transitions]
    cause = f"drive fault: drive {NODE} emergency 0x{EMCY_CODE:04X}"
    fault, degraded = (t for t in run.transitions if t.target in (State.FAULT, State.DEGRADED))
    assert (fault.source, fault.cause) == (State.ACTIVE, cause)
    assert degraded.cause == f"degraded after: {cause}"
    assert run.transitions[-1] is degraded  # latched
    assert sup.lost_drive == 1
    rec = run.record[run.record[:, IX["t_s"]] >= LOSS_AT_S + 1.0]
    healthy = rec[:, [T_COLS[0], T_COLS[2]]]
    lim = rig.controller.limits
    rms, rms_safe = _swing_rms_deg(run), _swing_rms_deg(safe)
    print(
        f"through the bus: healthy cables {healthy.min():.1f}..{healthy.max():.1f} N, braked "
        f"cable {rec[:, T_COLS[1]].min():.1f}..{rec[:, T_COLS[1]].max():.1f} N; swing RMS "
        f"{rms:.2f} deg degraded vs {rms_safe:.2f} deg safe"
    )
    assert healthy.min() >= lim.slack_margin_n + ANTI_SWING_MARGIN_N
    assert healthy.max() <= lim.t_max_n
    assert rec[:, IX["T_lift_N"]].min() >= 0.10 * rig.weight_n
    assert rms < rms_safe
