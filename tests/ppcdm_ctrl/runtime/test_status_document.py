"""The status document and the latch cause, on a daemon stand-in (no loop, no bus)."""

from __future__ import annotations

from types import SimpleNamespace

from ppcdm_ctrl.control.supervisor import State, Transition
from ppcdm_ctrl.runtime.latch import LatchRecord
from ppcdm_ctrl.runtime.status_document import (
    describe_transition,
    latch_cause,
    status_document,
)


def _daemon(latch: LatchRecord | None = None, state: State | None = None, cause: str = ""):
    sup = None if state is None else SimpleNamespace(state=state, cause=cause)
    ctl = None if sup is None else SimpleNamespace(supervisor=sup)
    return SimpleNamespace(latch=latch, controller=ctl, loop=None, armed=False)


def test_starting_document_says_starting_and_carries_the_latch():
    latch = LatchRecord(cause="drive 2 emergency", state="SAFE", utc="2026-12-18T00:00:00Z")
    doc = status_document(_daemon(latch))
    assert doc["state"] == "STARTING"
    assert doc["latched"] and doc["latch_cause"] == "drive 2 emergency"
    assert doc["latch"]["state"] == "SAFE"


def test_latch_on_disk_wins_over_the_supervisor():
    latch = LatchRecord(cause="from disk", state="FAULT", utc="u")
    assert latch_cause(_daemon(latch, State.SAFE, "from supervisor")) == "from disk"


def test_unwritten_safe_counts_as_latched_but_hold_does_not():
    assert latch_cause(_daemon(None, State.SAFE, "slack")) == "slack"
    assert latch_cause(_daemon(None, State.DEGRADED, "drive 1 lost")) == "drive 1 lost"
    assert latch_cause(_daemon(None, State.HOLD, "swing sensor stale")) is None
    assert latch_cause(_daemon(None, State.ACTIVE)) is None


def test_transition_is_timed_from_the_first_tick():
    t = Transition(t_s=12.5, source=State.ACTIVE, target=State.SAFE, cause="slack cable 2")
    assert describe_transition(t, 10.0) == "2.500 s ACTIVE->SAFE: slack cable 2"
