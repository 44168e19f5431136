"""True tensions in the offline closed loop: the lifting cable never near slack, the anti-swing
cables above the slack threshold plus a margin, and a lost winch (DEGRADED vs SAFE).

The slack guard (ppcdm_ctrl/control/slack_guard.py, on by default) is what keeps the lifting
cable above DNV-RP-H103's 10 % of m g; the hard case gives the cables a lift limit of 95 % of
the weight (the allocation alone lets them take the lifting cable down to 2 % of m g: measured
with the guard off, below). Figures are the plant's truth, every physics step from the first
ACTIVE tick (after the engage ramp) or from one second after the drive loss.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from shipped_config import make_scenario, shipped_rig

from ppcdm_ctrl.control.supervisor import State
from ppcdm_ctrl.model.params import Rig
from ppcdm_ctrl.tools.offline import TICK_COLUMNS, ClosedLoopRun, run_closed_loop
from sim_plant.observe import TRUTH_INDEX as IX

LAWS = ("acat", "hold")
T_COLS = [IX["T1_N"], IX["T2_N"], IX["T3_N"]]
STATE_COL = TICK_COLUMNS.index("state")
DNV_FLOOR = 0.10  # lifting-cable tension >= 10 % of the static weight
# the anti-swing criterion: the supervisor's slack threshold plus this (docs/control.md)
ANTI_SWING_MARGIN_N = 5.0


def _rig(**changes: dict) -> Rig:
    """The shipped rig with *changes* (section -> {key: value}) in ``controller``."""
    data = shipped_rig().model_dump()
    for section, values in changes.items():
        target = data["controller"] if section == "controller" else data["controller"][section]
        target.update(values)
    return Rig.model_validate(data)


def _from_active(run: ClosedLoopRun) -> np.ndarray:
    states = run.ticks[:, STATE_COL].astype(int)
    active = np.nonzero(states == int(State.ACTIVE))[0]
    assert active.size, "never ACTIVE"
    t0 = run.ticks[active[0], 0] + 0.2
    return run.record[run.record[:, IX["t_s"]] >= t0]


@pytest.mark.parametrize("law", LAWS)
def test_lifting_cable_stays_above_the_dnv_floor_on_a_hard_case(law: str) -> None:
    rig = _rig(limits={"lift_fraction": 0.95})
    run = run_closed_loop(rig, make_scenario("table4-10deg", duration_s=12.0), law)
    rec = _from_active(run)
    lift = rec[:, IX["T_lift_N"]] / rig.weight_n
    tens = rec[:, T_COLS]
    lim = rig.controller.limits
    print(f"{law}: lifting cable min {100 * lift.min():.1f} % m g, cables {tens.min():.1f} N")
    assert lift.min() >= DNV_FLOOR
    assert tens.min() >= lim.slack_margin_n + ANTI_SWING_MARGIN_N
    assert tens.max() <= lim.t_max_n
    assert run.controller.supervisor.state == State.ACTIVE


def test_the_hard_case_is_hard_without_the_guard() -> None:
    """The same run with the guard off (the target shaping's approach too) goes below the DNV
    floor: the test above measures the guard, not the case."""
    rig = _rig(limits={"lift_fraction": 0.95, "slack_guard": False, "approach_s": 0.0})
    run = run_closed_loop(rig, make_scenario("table4-10deg", duration_s=12.0), "acat")
    lift = _from_active(run)[:, IX["T_lift_N"]] / rig.weight_n
    assert lift.min() < DNV_FLOOR


def test_the_default_rig_runs_the_guard() -> None:
    """The shipped config has the guard on: the tests above measure what ships."""
    lim = shipped_rig().controller.limits
    assert lim.slack_guard
    assert lim.t_min_n + lim.floor_headroom_n <= lim.t_pre_n


LOSS_AT_S = 5.0
LOST = 2  # cable II


def _drive_loss(mode: str, law: str, duration_s: float = 12.0) -> tuple[ClosedLoopRun, Rig]:
    rig = _rig(supervisor={"on_drive_loss": mode})

    def lose(backend, now_s: float) -> None:
        if now_s >= LOSS_AT_S and backend.lost_drive < 0:
            backend.lose_drive(LOST - 1, f"drive {LOST} emergency (test)")

    scenario = make_scenario("table4-10deg", duration_s=duration_s)
    return run_closed_loop(rig, scenario, law, before_read=lose), rig


def _swing_rms_deg(run: ClosedLoopRun) -> float:
    rec = run.record[run.record[:, IX["t_s"]] >= LOSS_AT_S + 1.0]
    tx, ty = rec[:, IX["theta_x_rad"]], rec[:, IX["theta_y_rad"]]
    return math.degrees(float(np.sqrt(np.mean(tx**2 + ty**2))))


@pytest.mark.parametrize("law", LAWS)
def test_a_lost_winch_degraded_keeps_damping_within_limits(law: str) -> None:
    safe, _ = _drive_loss("safe", law)
    run, rig = _drive_loss("degraded", law)
    sup = run.controller.supervisor
    assert sup.state == State.DEGRADED
    trs = [t for t in run.transitions if t.target in (State.FAULT, State.DEGRADED)]
    assert [t.target for t in trs] == [State.FAULT, State.DEGRADED]
    assert trs[0].source == State.ACTIVE
    assert trs[0].cause == f"drive fault: drive {LOST} emergency (test)"
    assert trs[1].cause == f"degraded after: {trs[0].cause}"
    assert sup.lost_drive == LOST - 1
    assert safe.controller.supervisor.state == State.SAFE
    rec = run.record[run.record[:, IX["t_s"]] >= LOSS_AT_S + 1.0]
    healthy = rec[:, [c for i, c in enumerate(T_COLS) if i != LOST - 1]]
    lim = rig.controller.limits
    print(
        f"{law}: healthy cables {healthy.min():.1f}..{healthy.max():.1f} N; swing RMS "
        f"{_swing_rms_deg(run):.2f} deg degraded vs {_swing_rms_deg(safe):.2f} deg safe"
    )
    assert lim.slack_margin_n + ANTI_SWING_MARGIN_N <= healthy.min()
    assert healthy.max() <= lim.t_max_n
    assert rec[:, IX["T_lift_N"]].min() >= DNV_FLOOR * rig.weight_n
    assert _swing_rms_deg(run) < _swing_rms_deg(safe)
