"""first_tick_s: when a run's supervisor first entered a state (the benchmarks' counting start)."""

from __future__ import annotations

import math

import numpy as np

from ppcdm_ctrl.control.supervisor import State
from ppcdm_ctrl.tools.offline import TICK_COLUMNS, first_tick_s


def _ticks(states: list[State]) -> np.ndarray:
    ticks = np.zeros((len(states), len(TICK_COLUMNS)))
    ticks[:, 0] = 0.005 * np.arange(len(states))
    ticks[:, TICK_COLUMNS.index("state")] = [int(s) for s in states]
    return ticks


def test_the_first_tick_in_the_state_gives_its_time() -> None:
    states = [State.IDLE, State.PRETENSION, State.PRETENSION, State.ACTIVE, State.ACTIVE]
    assert first_tick_s(_ticks(states), State.ACTIVE) == 0.015
    assert first_tick_s(_ticks(states), State.PRETENSION) == 0.005


def test_a_state_never_entered_gives_inf() -> None:
    assert math.isinf(first_tick_s(_ticks([State.IDLE, State.PRETENSION]), State.ACTIVE))
