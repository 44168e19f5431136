"""The crane base's lever above the ship's sway axis as a rig-file key
(``ship.base_above_sway_axis_m``), read by the controller and its hold feed-forward."""

from __future__ import annotations

from pathlib import Path

import pytest

from hal.types import SensorSnapshot
from ppcdm_ctrl.control.controller import Controller
from ppcdm_ctrl.control.supervisor import State
from ppcdm_ctrl.model.config_loader import ConfigError
from ppcdm_ctrl.model.params import Rig, load_rig
from ppcdm_ctrl.runtime.daemon import RegistryBackends, sway_lever_m

RIG_FILE = Path(__file__).resolve().parents[3] / "config" / "rig.yaml"
RIG = load_rig(RIG_FILE)
DT = 1.0 / RIG.controller.rate_hz
LEVER_M = 8.28
ROLL_ACC = 0.05  # rad/s², a sea-state-3 roll acceleration


def _snap(t: float, roll_acc: float) -> SensorSnapshot:
    lim = RIG.controller.limits
    return SensorSnapshot(
        swing_t_s=t,
        theta_x_rad=1e-6 * (-1) ** round(t / DT),
        theta_y_rad=0.0,
        load_t_s=t,
        tension_n=[lim.t_pre_n] * 3,
        lift_tension_n=0.9 * RIG.weight_n,
        ship_t_s=t,
        roll_rad=0.5 * roll_acc * t * t,
        pitch_rad=0.0,
        roll_rate_rad_s=roll_acc * t,
        pitch_rate_rad_s=0.0,
        crane_t_s=t,
        hoist_m=RIG.payload.hoist_length_m,
        slew_rad=RIG.crane.slew_rad,
        luff_rad=RIG.crane.luff_rad,
        winch_t_s=t,
        drum_angle_rad=[0.0, 0.0, 0.0],
        drives_ok=True,
    )


def _demand_y(ctl: Controller, roll_acc: float) -> float:
    """The hold law's y demand after a steady roll acceleration has reached ACTIVE."""
    ctl.start(0.0)
    for k in range(1, 120):
        ctl.tick(k * DT, DT, _snap(k * DT, roll_acc))
    assert ctl.supervisor.state == State.ACTIVE
    return ctl.last.force_demand_n[1]


def test_the_key_defaults_to_zero_and_is_validated_naming_the_key(tmp_path: Path) -> None:
    assert Rig().ship.base_above_sway_axis_m == 0.0
    bad = tmp_path / "rig.yaml"
    text = RIG_FILE.read_text()
    assert "  base_above_sway_axis_m: 0.0\n" in text
    bad.write_text(
        text.replace("  base_above_sway_axis_m: 0.0\n", "  base_above_sway_axis_m: -1.0\n")
    )
    with pytest.raises(ConfigError) as exc:
        load_rig(bad)
    assert "ship.base_above_sway_axis_m" in str(exc.value) and "-1.0" in str(exc.value)


def test_the_controller_reads_the_lever_from_the_rig_file() -> None:
    rig = RIG.on_ship(LEVER_M)
    assert rig.ship.base_above_sway_axis_m == LEVER_M
    assert Controller(rig, "hold").cables.base_z_m == LEVER_M
    assert Controller(rig, "hold", base_z_m=1.0).cables.base_z_m == 1.0  # explicit wins
    assert Controller(RIG, "hold").cables.base_z_m == 0.0


def test_the_hold_feedforward_uses_the_lever() -> None:
    """A roll acceleration φ̈ accelerates the hold point sideways by ~ -z φ̈: the lever
    adds m · lever · φ̈ to the y demand (20 kg · 8.28 m · 0.05 rad/s² = 8.3 N)."""
    low = _demand_y(Controller(RIG, "hold"), ROLL_ACC)
    high = _demand_y(Controller(RIG.on_ship(LEVER_M), "hold"), ROLL_ACC)
    expected = RIG.payload.mass_kg * LEVER_M * ROLL_ACC
    assert abs(high - low) == pytest.approx(expected, rel=0.1)


def test_the_daemon_takes_the_rig_files_lever_unless_an_emulated_world_fixes_one() -> None:
    """The real rig (no plant) used 0 before the key existed; now the rig file's value."""
    rig = RIG.on_ship(LEVER_M)
    assert sway_lever_m(rig, RegistryBackends()) == LEVER_M

    class World(RegistryBackends):
        base_z_m = 2.5

    assert sway_lever_m(rig, World()) == 2.5


def test_a_reload_refuses_a_changed_lever() -> None:
    """The cable model was built with the lever at start: a change needs a restart."""
    from ppcdm_ctrl.model.reload_rules import reload_problem

    why = reload_problem(RIG, RIG.on_ship(LEVER_M))
    assert why.startswith("ship.base_above_sway_axis_m: the crane's place on the ship")
