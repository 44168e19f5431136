"""The tension loop in torque mode (ppcdm_ctrl/control/tension_loop.py) and its predictor
(tension_predictor.py) against the plant's own cable + winch laws (sim_plant/cables.py), one
cable at a fixed geometric length, the drum under the loop's torque held over each tick."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from hal.types import DriveCommand, DriveMode
from ppcdm_ctrl.control.tension_loop import TensionLoop
from ppcdm_ctrl.model.params import Rig, load_rig
from ppcdm_ctrl.model.params import TensionLoop as TensionLoopParams
from sim_plant.cables import CableWinchModel, cable_tension, winch_acceleration

RIG = load_rig(Path(__file__).resolve().parents[3] / "config" / "rig.yaml")
DT = 1.0 / RIG.controller.rate_hz
PHYSICS_DT = 0.001
LENGTHS = (1.0, 0.45, 0.6)  # m: the rig's cables are 0.4..1.1 m long
# these cases hand the loop the exact length rates (0): its friction model may be the drum's own,
# not the wider one the shipped config needs for the estimated, noisy ones
EXACT_RATE_WIDTH_M_S = RIG.winch.drum_radius_m * 0.05


def _loop(**updates) -> TensionLoop:
    updates = {"friction_speed_width_m_s": EXACT_RATE_WIDTH_M_S, **updates}
    tl = RIG.controller.tension_loop.model_copy(update=updates)
    cfg = RIG.controller.model_copy(update={"tension_loop": tl})
    return TensionLoop(cfg, RIG.winch, RIG.cable)


class Cables:
    """Three cables of fixed geometric lengths, their drums driven by torque (RK4, 1 ms)."""

    def __init__(self, rig: Rig, tension_n: float) -> None:
        model = CableWinchModel.from_params(rig.cable, rig.winch)
        self.p = model.vector()
        self.L = LENGTHS
        self.l = [model.free_length_for(L, tension_n) for L in LENGTHS]
        self.v = [0.0, 0.0, 0.0]

    def tension(self, i: int) -> float:
        return cable_tension(self.p, self.L[i], 0.0, self.l[i], self.v[i])

    def step(self, i: int, torque: float) -> None:
        p, L = self.p, self.L[i]

        def f(x: float, v: float) -> tuple[float, float]:
            return v, winch_acceleration(p, cable_tension(p, L, 0.0, x, v), v, torque)

        x, v, h = self.l[i], self.v[i], PHYSICS_DT
        k1 = f(x, v)
        k2 = f(x + 0.5 * h * k1[0], v + 0.5 * h * k1[1])
        k3 = f(x + 0.5 * h * k2[0], v + 0.5 * h * k2[1])
        k4 = f(x + h * k3[0], v + h * k3[1])
        self.l[i] = x + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        self.v[i] = v + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])


def _targets(n_ticks: int, jitter_n: float, seed: int = 3) -> np.ndarray:
    """Targets as the laws send them: a slow swing plus a tick-to-tick jitter (1 sigma)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_ticks) * DT
    base = 60.0 + 25.0 * np.sin(2 * math.pi * 0.6 * t)
    return base[:, None] + rng.normal(0.0, jitter_n, (n_ticks, 3))


def _track(loop: TensionLoop, targets: np.ndarray, settle: int = 40) -> np.ndarray:
    """True minus target tension (N) at every physics step after *settle* ticks."""
    cables = Cables(RIG, float(targets[0, 0]))
    cmd = DriveCommand()
    steps = round(DT / PHYSICS_DT)
    errors = []
    for k, target in enumerate(targets):
        measured = [cables.tension(i) for i in range(3)]
        loop.run(tuple(target), (0.0, 0.0, 0.0), measured, DT, cmd, True, LENGTHS)
        assert cmd.mode == DriveMode.TORQUE
        for _ in range(steps):
            for i in range(3):
                cables.step(i, cmd.torque_n_m[i])
            if k >= settle:
                errors.append([cables.tension(i) - target[i] for i in range(3)])
    return np.asarray(errors)


def _rms(e: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(e**2, axis=0))


@pytest.mark.parametrize(("jitter_n", "ratio"), [(0.0, 0.35), (3.0, 0.85)])
def test_the_predictor_cuts_the_tracking_error(jitter_n: float, ratio: float) -> None:
    """Smooth targets: the drum's lag on the stiff cable was nearly all the error (measured
    0.2x with the predictor). Jittery ones: each tick's step stays until the drum has moved, a
    part no command held over the tick removes (measured 0.7-0.8x)."""
    targets = _targets(400, jitter_n)
    without = _rms(_track(_loop(predictive=False), targets))
    with_ = _rms(_track(_loop(), targets))
    assert np.all(with_ < ratio * without), (with_, without)
    assert np.all(without > 0.8)  # the case has an error to cut


def test_a_target_step_is_reached_within_two_ticks() -> None:
    n = 60
    targets = np.full((n, 3), 40.0)
    targets[30:] = 60.0
    steps = round(DT / PHYSICS_DT)
    for predictive, reached in ((True, True), (False, False)):
        e = _track(_loop(predictive=predictive), targets, settle=0)
        after = e[(30 + 2) * steps : (30 + 4) * steps]  # the 3rd and 4th tick after the step
        assert (np.max(np.abs(after)) < 2.0) == reached, (predictive, np.max(np.abs(after)))


def test_without_trusted_lengths_the_stiffness_stays_and_without_any_it_is_off() -> None:
    loop = _loop()
    cmd = DriveCommand()
    target, measured = (40.0, 40.0, 40.0), [40.0, 40.0, 40.0]
    loop.run(target, (0.0, 0.0, 0.0), measured, DT, cmd, False, LENGTHS)
    assert all(math.isnan(loop.predictor.stiffness_n_m(i)) for i in range(3))
    plain = _loop(predictive=False)
    plain_cmd = DriveCommand()
    plain.run(target, (0.0, 0.0, 0.0), measured, DT, plain_cmd, False, LENGTHS)
    assert list(cmd.torque_n_m) == list(plain_cmd.torque_n_m)  # no stiffness: no correction
    loop.run(target, (0.0, 0.0, 0.0), measured, DT, cmd, True, LENGTHS)
    k = [loop.predictor.stiffness_n_m(i) for i in range(3)]
    assert k == pytest.approx([RIG.cable.axial_stiffness_n / L for L in LENGTHS])
    loop.run(target, (0.0, 0.0, 0.0), measured, DT, cmd, False, (2.0, 2.0, 2.0))  # HOLD
    assert [loop.predictor.stiffness_n_m(i) for i in range(3)] == k


def test_a_command_written_elsewhere_restarts_the_estimate_from_the_load_cells() -> None:
    loop = _loop()
    cmd = DriveCommand()
    for _ in range(5):
        loop.run((50.0, 50.0, 50.0), (0.0, 0.0, 0.0), [40.0] * 3, DT, cmd, True, LENGTHS)
    assert loop.predictor.estimate_n(0) != 40.0
    cmd.torque_n_m[0] = RIG.winch.drum_radius_m * 15.0  # a passive tick's pretension torque
    loop.run((50.0, 50.0, 50.0), (0.0, 0.0, 0.0), [41.0] * 3, DT, cmd, True, LENGTHS)
    # primed from the sample, then stepped over the tick under the new command
    fresh = _loop()
    fresh_cmd = DriveCommand()
    fresh.run((50.0, 50.0, 50.0), (0.0, 0.0, 0.0), [41.0] * 3, DT, fresh_cmd, True, LENGTHS)
    assert loop.predictor.estimate_n(0) == pytest.approx(fresh.predictor.estimate_n(0))


def test_the_torque_stays_within_the_tension_cap() -> None:
    loop = _loop()
    cmd = DriveCommand()
    cap = RIG.winch.drum_radius_m * RIG.controller.limits.t_max_n
    for k in range(20):
        target = 250.0 if k % 2 else 20.0
        loop.run((target,) * 3, (0.0, 0.0, 0.0), [20.0] * 3, DT, cmd, True, LENGTHS)
        assert all(0.0 <= t <= cap for t in cmd.torque_n_m)


@pytest.mark.parametrize(("key", "value"), [("observer_gain", 1.5), ("observer_rate_gain", -0.1)])
def test_observer_gains_out_of_range_are_refused_by_name(key: str, value: float) -> None:
    with pytest.raises(ValidationError, match=key):
        TensionLoopParams(**{key: value})


@pytest.mark.parametrize("width", [0.00125, 0.05, 0.2])
def test_the_friction_feed_forward_turns_over_the_configured_width(width: float) -> None:
    loop = _loop(predictive=False, friction_speed_width_m_s=width)
    cmd = DriveCommand()
    r, w = RIG.winch.drum_radius_m, RIG.winch
    visc, coul = w.viscous_friction_n_m_s / r**2, w.coulomb_friction_n_m / r
    for rate in (-0.01, 0.004, 0.08):
        loop.run((20.0,) * 3, (rate,) * 3, [20.0] * 3, DT, cmd, True, LENGTHS)
        expected = 20.0 - visc * rate - coul * math.tanh(rate / width)
        assert cmd.torque_n_m[0] / r == pytest.approx(expected, abs=1e-9)


def test_a_few_mm_s_of_rate_noise_no_longer_flips_the_whole_coulomb_friction() -> None:
    # the estimated length rate's noise is some 0.01 m/s: at the drum's own tanh width a +-3 mm/s
    # flicker swung the feed-forward by 2 x the Coulomb force; at the shipped width by under half
    r = RIG.winch.drum_radius_m
    coul = RIG.winch.coulomb_friction_n_m / r
    cmd = DriveCommand()

    def swing(**updates) -> float:
        loop = _loop(predictive=False, **updates)
        out = []
        for rate in (0.003, -0.003):
            loop.run((20.0,) * 3, (rate,) * 3, [20.0] * 3, DT, cmd, True, LENGTHS)
            out.append(cmd.torque_n_m[0] / r)
        return abs(out[0] - out[1])

    shipped = RIG.controller.tension_loop.friction_speed_width_m_s
    assert swing(friction_speed_width_m_s=EXACT_RATE_WIDTH_M_S) > 1.9 * coul
    assert swing(friction_speed_width_m_s=shipped) < 0.25 * coul


def test_a_friction_width_narrower_than_the_drums_is_refused_with_the_predictor() -> None:
    data = RIG.model_dump()
    data["controller"]["tension_loop"]["friction_speed_width_m_s"] = 1e-4
    with pytest.raises(ValidationError, match=r"friction_speed_width_m_s 0\.0001") as err:
        Rig.model_validate(data)
    assert "winch.drum_radius_m" in str(err.value)
    data["controller"]["tension_loop"]["predictive"] = False
    Rig.model_validate(data)  # the feed-forward alone steps nothing: accepted
    with pytest.raises(ValidationError, match="friction_speed_width_m_s"):
        TensionLoopParams(friction_speed_width_m_s=0.0)
