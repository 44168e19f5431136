"""Losing one winch: the supervisor's DEGRADED state and the two-cable allocation.

With ``controller.supervisor.on_drive_loss: degraded`` a fault of one drive alone (the snapshot
names its cable in ``lost_drive``) in ACTIVE or HOLD is a FAULT for one tick, then DEGRADED,
latched until an operator reset; the cause names the drive. Anything else that goes wrong in
DEGRADED (another drive, a slack healthy cable, untrusted swing data, a stop) ends in SAFE.
With the default ``safe`` the same fault ends in SAFE, as before. The closed loop: a drive lost
in the offline sim keeps the healthy cables within their limits and the swing below SAFE's.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hal.types import SensorSnapshot
from ppcdm_ctrl.control.allocation import AllocationLimits, allocate_two_cable
from ppcdm_ctrl.control.supervisor import Outcome, State, Supervisor
from ppcdm_ctrl.model.params import Limits, Rig, SupervisorSettings
from tests.ppcdm_ctrl.control.test_supervisor import DT, RANGES, Feed

LIM = Limits()
LOST = 1  # cable II
WHY = "drive 2 emergency 0x2310"


def _active(mode: str) -> tuple[Supervisor, Feed, float]:
    sup, feed, t = Supervisor(LIM, RANGES, mode), Feed(), 1.0
    sup.start(t)
    for k in range(4):
        t += DT
        done = Outcome(finished=State.PRETENSION) if k == 3 else Outcome()
        sup.judge(t, feed.snap(t), outcome=done)
    assert sup.state == State.ACTIVE
    return sup, feed, t


def _lost(feed: Feed, t: float, **kw) -> SensorSnapshot:
    return feed.snap(t, drives_ok=False, drive_fault=WHY, lost_drive=LOST, **kw)


def test_default_is_safe() -> None:
    assert SupervisorSettings().on_drive_loss == "safe"
    assert Rig().controller.supervisor.on_drive_loss == "safe"


def test_mode_is_checked_with_a_clear_message() -> None:
    with pytest.raises(ValueError, match="on_drive_loss"):
        SupervisorSettings.model_validate({"on_drive_loss": "limp"})


@pytest.mark.parametrize("mode, end", [("safe", State.SAFE), ("degraded", State.DEGRADED)])
def test_one_drive_lost_goes_through_fault(mode: str, end: State) -> None:
    sup, feed, t = _active(mode)
    t += DT
    assert sup.judge(t, _lost(feed, t)) == State.FAULT
    assert sup.cause == f"drive fault: {WHY}"
    t += DT
    assert sup.judge(t, _lost(feed, t)) == end
    last = sup.transitions[-1]
    assert (last.source, last.target) == (State.FAULT, end)
    assert WHY in last.cause
    assert last.cause.startswith("degraded after" if end == State.DEGRADED else "safe state")
    assert sup.lost_drive == (LOST if end == State.DEGRADED else -1)


def test_degraded_is_latched_until_reset() -> None:
    sup, feed, t = _active("degraded")
    for _ in range(2):
        t += DT
        sup.judge(t, _lost(feed, t))
    for _ in range(400):  # 2 s: still the same lost drive, nothing else wrong
        t += DT
        assert sup.judge(t, _lost(feed, t)) == State.DEGRADED
    # the drive comes back (fault reset on the drive): still latched
    t += DT
    assert sup.judge(t, feed.snap(t)) == State.DEGRADED
    sup.reset(t)
    assert sup.state == State.IDLE and sup.lost_drive == -1
    assert sup.transitions[-1].cause == "reset by operator"


@pytest.mark.parametrize(
    "what, overrides, cause",
    [
        ("another drive", {"lost_drive": 2, "drive_fault": "drive 3 emergency"}, "drive 3"),
        ("two drives", {"lost_drive": -1, "drive_fault": "drive 2 and 3"}, "drive fault"),
        ("a healthy cable slack", {"tension_n": [1.0, 20.0, 20.0]}, "cable 1 slack"),
        ("swing data stale", {"swing_t_s": -1.0}, "swing-angle sensor stale"),
    ],
)
def test_anything_else_in_degraded_ends_safe(what: str, overrides: dict, cause: str) -> None:
    sup, feed, t = _active("degraded")
    for _ in range(2):
        t += DT
        sup.judge(t, _lost(feed, t))
    assert sup.state == State.DEGRADED
    t += DT
    snap = _lost(feed, t)
    for name, value in overrides.items():
        setattr(snap, name, value)
    assert sup.judge(t, snap) == State.FAULT, what
    assert cause in sup.cause and "in DEGRADED, cable 2 lost" in sup.cause
    t += DT
    assert sup.judge(t, _lost(feed, t)) == State.SAFE


def test_lost_cable_may_go_slack_but_not_overload() -> None:
    sup, feed, t = _active("degraded")
    for _ in range(2):
        t += DT
        sup.judge(t, _lost(feed, t))
    t += DT
    assert sup.judge(t, _lost(feed, t, tension_n=[20.0, 0.5, 20.0])) == State.DEGRADED
    t += DT
    over = LIM.t_max_n + LIM.overload_margin_n + 1.0
    assert sup.judge(t, _lost(feed, t, tension_n=[20.0, over, 20.0])) == State.FAULT
    assert "cable 2 overloaded" in sup.cause


def test_stop_in_degraded_goes_safe() -> None:
    sup, feed, t = _active("degraded")
    for _ in range(2):
        t += DT
        sup.judge(t, _lost(feed, t))
    sup.request_stop(t)
    assert sup.state == State.SAFE
    assert "cable 2 lost" in sup.cause


def test_drive_loss_in_pretension_is_safe_even_in_degraded_mode() -> None:
    sup, feed, t = Supervisor(LIM, RANGES, "degraded"), Feed(), 1.0
    sup.start(t)
    t += DT
    assert sup.judge(t, _lost(feed, t)) == State.FAULT
    t += DT
    assert sup.judge(t, _lost(feed, t)) == State.SAFE


# --- the two-cable allocation ----------------------------------------------------------------

ALIM = AllocationLimits(t_min_n=10.0, t_max_n=260.0, lift_max_n=166.0, t_pre_n=15.0)
# three cables at 120 deg in the deck plane, 45 deg up
C = math.cos(math.radians(45.0))
ANG = [math.radians(a) for a in (90.0, 210.0, 330.0)]
A = [[C * math.cos(a) for a in ANG], [C * math.sin(a) for a in ANG]]
EZ = [C, C, C]


@pytest.mark.parametrize("lost", [0, 1, 2])
@pytest.mark.parametrize("fx, fy", [(10.0, 0.0), (0.0, -8.0), (-5.0, 6.0), (400.0, 300.0)])
def test_two_cable_allocation_realises_the_demand_within_bounds(
    lost: int, fx: float, fy: float
) -> None:
    res = allocate_two_cable(A, EZ, (fx, fy), ALIM, lost)
    fb = res.pretension_n
    healthy = [i for i in range(3) if i != lost]
    t = res.tensions_n
    assert t[lost] == fb[lost]  # not commanded: its pretension share
    for i in healthy:
        assert ALIM.t_min_n - 1e-9 <= t[i] <= ALIM.t_max_n + 1e-9
    assert sum(e * x for e, x in zip(EZ, t, strict=True)) <= ALIM.lift_max_n + 1e-9
    # the healthy cables' increment realises gamma * F_d
    inc = np.array(t) - np.array(fb)
    got = np.array(A) @ inc
    assert np.allclose(got, [res.gamma * fx, res.gamma * fy], atol=1e-9)
    assert 0.0 < res.gamma <= 1.0
    assert res.saturated == (res.gamma < 1.0)
