"""The tension predictor (ppcdm_ctrl/control/tension_predictor.py) on configurations away from
the shipped one, on short ticks and across reloads: it must never raise in the tick, never run
away, and never restart from an estimate of a command the drives no longer run on."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from hal.types import DriveCommand, SensorSnapshot
from ppcdm_ctrl.control.controller import Controller
from ppcdm_ctrl.control.supervisor import State
from ppcdm_ctrl.control.tension_loop import TensionLoop
from ppcdm_ctrl.control.tension_predictor import (
    CORRECTION_LIMIT_N,
    MAX_SUBSTEP_S,
    TensionPredictor,
    stable_substep_s,
)
from ppcdm_ctrl.model.params import Rig, load_rig

RIG = load_rig(Path(__file__).resolve().parents[3] / "config" / "rig.yaml")
DT = 1.0 / RIG.controller.rate_hz
T_MAX = RIG.controller.limits.t_max_n
R_DRUM = RIG.winch.drum_radius_m
ZERO3 = (0.0, 0.0, 0.0)


def _rig(**cable_updates) -> Rig:
    return RIG.model_copy(update={"cable": RIG.cable.model_copy(update=cable_updates)})


def _forces(cmd: DriveCommand) -> list[float]:
    return [t / R_DRUM for t in cmd.torque_n_m]


def _with_predictive(on: bool):
    c = RIG.controller
    return c.model_copy(
        update={"tension_loop": c.tension_loop.model_copy(update={"predictive": on})}
    )


# --- 1. an undamped cable model ---------------------------------------------------------------


def test_an_undamped_cable_model_does_not_raise_in_the_tick() -> None:
    rig = _rig(damping_n_s_m=0.0)
    loop = TensionLoop(rig.controller, rig.winch, rig.cable)
    cmd = DriveCommand()
    for _ in range(20):
        loop.run((50.0,) * 3, ZERO3, [40.0] * 3, DT, cmd, True, (1.0, 0.45, 0.6))
        assert all(0.0 <= f <= T_MAX for f in _forces(cmd))
    assert all(math.isfinite(loop.predictor.estimate_n(i)) for i in range(3))


# --- 2. stiff or heavily damped cable models --------------------------------------------------


@pytest.mark.parametrize(
    ("ea", "c", "length"), [(1e6, 300.0, 0.05), (2e4, 5e4, 0.4), (2e4, 300.0, 0.4)]
)
def test_stiff_or_damped_cable_models_are_stepped_stably(ea: float, c: float, length: float):
    """Without a fault the command stays near the target (it alternated 0 / t_max when the
    sub-step was a fixed 1 ms) and the estimate near the load cells."""
    rig = _rig(axial_stiffness_n=ea, damping_n_s_m=c)
    loop = TensionLoop(rig.controller, rig.winch, rig.cable)
    cmd = DriveCommand()
    for _ in range(30):
        loop.run((50.0,) * 3, ZERO3, [45.0] * 3, DT, cmd, True, (length,) * 3)
        assert all(abs(f - 50.0) < 20.0 for f in _forces(cmd)), _forces(cmd)
    assert abs(loop.predictor.estimate_n(0) - 45.0) < 10.0


def test_the_sub_step_follows_the_models_time_scales() -> None:
    shipped = stable_substep_s(RIG.winch, RIG.cable, 0.05)
    assert shipped == MAX_SUBSTEP_S  # the shipped rig keeps its 1 ms steps, even at 5 cm
    stiff = stable_substep_s(RIG.winch, _rig(axial_stiffness_n=1e6).cable, 0.05)
    damped = stable_substep_s(RIG.winch, _rig(damping_n_s_m=5e4).cable, 0.4)
    assert stiff < 0.5 * MAX_SUBSTEP_S and damped < 0.2 * MAX_SUBSTEP_S


@pytest.mark.parametrize(
    ("update", "key"),
    [({"axial_stiffness_n": 1e9}, "cable.axial_stiffness_n"), ({"damping_n_s_m": 1e6}, "damping")],
)
def test_a_cable_model_too_stiff_to_step_is_refused_at_construction(update, key) -> None:
    rig = _rig(**update)
    with pytest.raises(ValueError, match=re.escape(key)) as err:
        Controller(rig)
    assert "winch.inertia_kg_m2" in str(err.value)
    off = rig.model_copy(update={"controller": _with_predictive(False)})
    Controller(off)  # without the predictor the model is not stepped: accepted


def test_a_reload_turning_the_predictor_on_for_an_unsteppable_model_is_refused() -> None:
    rig = _rig(axial_stiffness_n=1e9).model_copy(update={"controller": _with_predictive(False)})
    ctl = Controller(rig)
    with pytest.raises(ValueError, match=r"cable\.axial_stiffness_n"):
        ctl.apply_tuning(_with_predictive(True))
    assert ctl.cfg.tension_loop.predictive is False  # nothing swapped in


def test_the_correction_is_bounded() -> None:
    pred = TensionPredictor(RIG.winch, RIG.cable)
    pred.set_length(0, 0.6, DT)
    pred.correct(0, 20.0, 0.2, 0.05)
    for target in (280.0, -200.0):
        v = pred.correction(0, target, target, 0.0)
        assert abs(v) == pytest.approx(CORRECTION_LIMIT_N)


def test_an_implausible_estimate_is_dropped_and_re_primed_from_the_load_cells() -> None:
    pred = TensionPredictor(RIG.winch, RIG.cable)
    pred.set_length(0, 0.6, DT)
    pred.correct(0, 50.0, 0.2, 0.05)
    pred.advance(0, 1e5, 0.0, DT, T_MAX)  # a model force no command gives
    assert math.isnan(pred.estimate_n(0))
    assert pred.reprimes == 1
    pred.correct(0, 47.0, 0.2, 0.05)
    assert pred.estimate_n(0) == 47.0


# --- 3. short ticks -------------------------------------------------------------------------


def _settled_loop() -> tuple[TensionLoop, DriveCommand]:
    loop = TensionLoop(RIG.controller, RIG.winch, RIG.cable)
    cmd = DriveCommand()
    for _ in range(40):
        loop.run((60.0,) * 3, ZERO3, [60.0] * 3, DT, cmd, True, (0.6,) * 3)
    return loop, cmd


@pytest.mark.parametrize("short_dt", [1e-6, 5e-4])
def test_a_short_tick_sizes_the_correction_on_the_nominal_period(short_dt: float) -> None:
    """The drive holds the command for the next period whatever this tick's dt: a 2 N target
    step on a short tick commands what it does on a nominal one (it commanded t_max)."""
    forces = []
    for dt in (DT, short_dt):
        loop, cmd = _settled_loop()
        loop.run((62.0,) * 3, ZERO3, [60.0] * 3, dt, cmd, True, (0.6,) * 3)
        forces.append(_forces(cmd)[0])
    assert forces[1] == pytest.approx(forces[0], abs=0.5), forces
    assert forces[0] - 62.0 < 10.0


def test_the_model_advances_by_the_elapsed_time_trusted_or_not() -> None:
    """Two half ticks move the estimate as one whole tick does; a tick of 1 us hardly at all."""
    results = []
    for dts in ((DT,), (DT / 2, DT / 2), (1e-6,)):
        pred = TensionPredictor(RIG.winch, RIG.cable)
        pred.set_length(0, 0.6, DT)
        pred.correct(0, 40.0, 0.2, 0.05)
        for dt in dts:
            pred.advance(0, 60.0, 0.0, dt, T_MAX)
        results.append(pred.estimate_n(0))
    assert results[0] > 41.0  # the 20 N step moved it
    assert results[1] == pytest.approx(results[0], abs=0.05 * (results[0] - 40.0))
    assert abs(results[2] - 40.0) < 0.01
    loop, cmd = _settled_loop()
    before = loop.predictor.estimate_n(0)
    loop.run((80.0,) * 3, ZERO3, [60.0] * 3, 1e-6, cmd, False, None)  # untrusted, short
    assert abs(loop.predictor.estimate_n(0) - before) < 0.05


# --- 4. reloads and passive ticks -----------------------------------------------------------


def _prime(ctl: Controller, tension: float) -> None:
    for _ in range(50):
        ctl.loop.run((tension,) * 3, ZERO3, [tension] * 3, DT, ctl.command, True, (0.6,) * 3)


def test_a_reload_off_and_on_restarts_the_predictor_from_the_load_cells() -> None:
    ctl = Controller(RIG)
    _prime(ctl, 150.0)
    assert ctl.loop.predictor.estimate_n(0) == pytest.approx(150.0, abs=1.0)
    ctl.apply_tuning(_with_predictive(False))
    assert math.isnan(ctl.loop.predictor.estimate_n(0))
    _prime(ctl, 20.0)
    ctl.apply_tuning(_with_predictive(True))
    forces = []
    for _ in range(6):
        ctl.loop.run((20.0,) * 3, ZERO3, [20.0] * 3, DT, ctl.command, True, (0.6,) * 3)
        forces.append(_forces(ctl.command)[0])
    assert all(abs(f - 20.0) < 1.0 for f in forces), forces  # it gave 0, 13, 86.6 N


def test_the_loop_restarts_the_predictor_after_ticks_it_did_not_predict() -> None:
    """Predictive off for a while, then on (a reload the controller did not see): the loop
    itself notices it did not predict the last command."""
    loop = TensionLoop(RIG.controller, RIG.winch, RIG.cable)
    cmd = DriveCommand()
    for _ in range(50):
        loop.run((150.0,) * 3, ZERO3, [150.0] * 3, DT, cmd, True, (0.6,) * 3)
    loop.cfg = _with_predictive(False)
    for _ in range(50):
        loop.run((20.0,) * 3, ZERO3, [20.0] * 3, DT, cmd, True, (0.6,) * 3)
    loop.cfg = _with_predictive(True)
    loop.run((20.0,) * 3, ZERO3, [20.0] * 3, DT, cmd, True, (0.6,) * 3)
    assert abs(_forces(cmd)[0] - 20.0) < 1.0
    assert abs(loop.predictor.estimate_n(0) - 20.0) < 1.0


def test_a_passive_tick_resets_the_predictor() -> None:
    ctl = Controller(RIG)
    _prime(ctl, 100.0)
    assert math.isfinite(ctl.loop.predictor.estimate_n(0))
    cmd = ctl.tick(0.0, DT, SensorSnapshot())  # never started: IDLE, passive
    assert ctl.last.state == State.IDLE and cmd.enable is False
    assert all(math.isnan(ctl.loop.predictor.estimate_n(i)) for i in range(3))


def test_the_model_friction_width_is_the_loops_and_never_narrower_than_the_drums() -> None:
    narrow = TensionPredictor(RIG.winch, RIG.cable)
    wide = TensionPredictor(RIG.winch, RIG.cable, friction_width_m_s=0.05)
    for pred in (narrow, wide):
        pred.set_length(0, 0.6, DT)
        pred.correct(0, 20.0, 0.2, 0.05)
        for _ in range(3):
            pred.advance(0, 20.0, 0.004, DT, T_MAX)
    # at 4 mm/s the drum's own tanh gives nearly the whole Coulomb force, the wide one a tenth:
    # the wide model's drum hauls in less against it, so its cable stays slacker
    assert wide.estimate_n(0) < narrow.estimate_n(0) - 0.1
    with pytest.raises(ValueError, match="narrower than the drum's own"):
        narrow.set_friction_width(0.1 * R_DRUM * 0.05)
