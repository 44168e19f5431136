"""The six_dof ship option (sim_plant/ship_translation.py, ship_factory, kinematics, observe):
surge, sway and heave from RAOs move the crane base; roll_pitch, the default, does not."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ppcdm_ctrl.model.params import Rig
from sim_plant.observe import TRUTH_INDEX
from sim_plant.plant import Plant
from sim_plant.run import run_scenario
from sim_plant.scenario import Scenario, WaveShipSpec, load_scenario, standard_scenarios
from sim_plant.ship import StillShip, WaveDrivenShip
from sim_plant.ship_factory import build_ship, build_translation
from sim_plant.ship_translation import WaveTranslation


def _sea(dof: str, duration_s: float = 2.0, sea_state: int = 2) -> Scenario:
    return Scenario.model_validate(
        {
            "name": f"ss{sea_state}-{dof}",
            "duration_s": duration_s,
            "base_height_m": 8.28,
            "ship": {"model": "waves", "sea_state": sea_state, "dof": dof, "start": "steady"},
        }
    )


def test_the_standard_scenarios_are_roll_pitch_only() -> None:
    """The paper's cases keep the fixed sway centre: no scenario file asks for six_dof."""
    for name in standard_scenarios():
        sc = load_scenario(name)
        assert getattr(sc.ship, "dof", "roll_pitch") == "roll_pitch", name
        assert build_translation(sc.ship, build_ship(sc.ship, sc.seed)) is None, name


def test_roll_pitch_gives_bit_identical_runs_with_and_without_the_option_spelled_out() -> None:
    implicit = Scenario.model_validate(
        {"name": "a", "duration_s": 1.0, "base_height_m": 8.28, "ship": {"model": "waves"}}
    )
    explicit = implicit.model_copy(
        update={"ship": WaveShipSpec.model_validate({"model": "waves", "dof": "roll_pitch"})}
    )
    a = run_scenario(Rig(), implicit).record
    b = run_scenario(Rig(), explicit).record
    assert np.array_equal(a, b)


def test_six_dof_heave_moves_the_crane_base() -> None:
    rig = Rig()
    rp, six = Plant(rig, _sea("roll_pitch")), Plant(rig, _sea("six_dof"))
    ship = build_ship(six.scenario.ship, six.scenario.seed)
    assert isinstance(ship, WaveDrivenShip)
    tr = build_translation(six.scenario.ship, ship)
    assert tr is not None
    t = np.arange(0.0, 2.0, 0.001)
    d, _, _ = tr.motion(t)
    # the boom tip E (row columns 0:3, inertial) differs by exactly d, at every step
    c_rp = rp.kinematics.chunk(0.0, len(t), 0.001)
    c_six = six.kinematics.chunk(0.0, len(t), 0.001)
    diff = c_six.rows[::2, 0:3] - c_rp.rows[::2, 0:3]
    assert diff[:-1] == pytest.approx(d, abs=1e-12)
    assert np.ptp(d[:, 2]) > 0.05  # the heave over 2 s of sea-state 2 is more than 5 cm


def test_heave_is_plausible_for_the_sea_state() -> None:
    """Heave std below the waves' (Hs/4, the RAO is <= 1 + resonance) and of its order."""
    for state, hs in ((1, 2.0), (2, 3.75), (3, 6.0)):
        ship = WaveDrivenShip.from_table(state, seed=1)
        tr = WaveTranslation(ship.omega, ship.slope_amplitudes, ship.roll_phases, ship.pitch_phases)
        assert 0.1 * hs / 4 < tr.heave_rms_m() < 1.5 * hs / 4, state


def test_the_rates_are_the_derivatives_of_the_motion() -> None:
    ship = WaveDrivenShip.from_table(2, seed=3)
    tr = WaveTranslation(ship.omega, ship.slope_amplitudes, ship.roll_phases, ship.pitch_phases)
    t = np.linspace(0.0, 30.0, 301)
    h = 1e-4
    _, dd, ddd = tr.motion(t)
    dp, ddp, _ = tr.motion(t + h)
    dm, ddm, _ = tr.motion(t - h)
    assert dd == pytest.approx((dp - dm) / (2 * h), abs=1e-6)
    assert ddd == pytest.approx((ddp - ddm) / (2 * h), abs=1e-5)


def test_a_pure_heave_leaves_the_deck_relative_payload_at_rest() -> None:
    """A hanging payload on a ship that only heaves (no roll, pitch, surge or sway) stays below
    the boom tip at its deck-relative height (observe subtracts the translation), while the
    heave acceleration shows in the lifting cable."""
    plant = Plant(Rig(), _sea("six_dof", duration_s=3.0), cables_attached=False)
    tr = plant.kinematics.translation
    assert tr is not None
    tr._amp[:, 0:2] = 0.0  # keep the heave only
    plant.kinematics.ship = StillShip()
    plant._advance_chunk()
    plant.state = plant._initial_state()
    z0 = plant.truth()[TRUTH_INDEX["z_deck_m"]]
    rows = []
    for _ in range(3000):
        plant.step()
        rows.append(plant.truth().copy())
    rec = np.array(rows)
    assert np.max(np.abs(rec[:, TRUTH_INDEX["theta_x_rad"]])) < 1e-6
    assert np.max(np.abs(rec[:, TRUTH_INDEX["theta_y_rad"]])) < 1e-6
    assert rec[:, TRUTH_INDEX["z_deck_m"]] == pytest.approx(z0, abs=1e-6)
    assert np.ptp(tr.motion(np.arange(0.0, 3.0, 0.01))[0][:, 2]) > 0.05
    assert np.ptp(rec[:, TRUTH_INDEX["T_lift_N"]]) > 1.0


def test_six_dof_is_refused_with_a_bad_heave_period() -> None:
    with pytest.raises(ValueError, match="heave_period_s"):
        WaveShipSpec.model_validate(
            {"model": "waves", "dof": "six_dof", "translation": {"heave_period_s": 0.0}}
        )
    assert math.isfinite(WaveShipSpec.model_validate({"model": "waves"}).translation.beam_m)
