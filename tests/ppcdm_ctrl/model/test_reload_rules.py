"""reload_problem: only the controller's tuning may change on a reload; safety limits, modes and
everything outside the controller need a restart, reported by their key path."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from ppcdm_ctrl.model.params import Rig, load_rig
from ppcdm_ctrl.model.reload_rules import RESTART_ONLY, changed_keys, reload_problem

RIG = load_rig(Path(__file__).resolve().parents[3] / "config" / "rig.yaml")


def _daemon_rule_before(old: Rig, new: Rig) -> str:
    """The daemon's ``_tuning_only`` as it was when reload_problem replaced it."""
    a, b = old.model_dump(), new.model_dump()
    for key in a:
        if key != "controller" and a[key] != b[key]:
            return f"{key}: only the controller tuning can be reloaded; restart for this change"
    for key in ("law", "rate_hz"):
        if a["controller"][key] != b["controller"][key]:
            return f"controller.{key}: cannot change while running; restart for this change"
    return ""


def _with(rig: Rig, dotted: str, value: Any) -> Rig:
    data = rig.model_dump()
    *sections, leaf = dotted.split(".")
    node = data
    for key in sections:
        node = node[key]
    assert leaf in node, dotted
    node[leaf] = value
    return Rig.model_validate(data)


TUNING = [
    ("controller.hold.stiffness_n_m", 700.0),
    ("controller.hold.feedforward", False),
    ("controller.acat.k_x_s", 3.0),
    ("controller.estimator.sigma_meas_deg", 0.08),
    ("controller.estimator.gate_sigma", 6.0),
    ("controller.tension_loop.integral_per_s", 4.0),
    ("controller.tension_loop.friction_feedforward", False),
    ("controller.assist.target_fraction", 0.9),
    ("controller.pretension_ramp_s", 0.2),
    ("controller.engage_ramp_s", 0.3),
]
RESTART = [
    ("controller.limits.t_max_n", 280.0, "a safety limit of the supervisor"),
    ("controller.limits.overload_margin_n", 40.0, "a safety limit of the supervisor"),
    ("controller.limits.stale_after_s", 0.1, "a safety limit of the supervisor"),
    ("controller.limits.pretension", "constant", "a safety limit of the supervisor"),
    ("controller.max_tension_rate_n_s", 3000.0, "a safety limit (the slew"),
    ("controller.mpc.max_tension_rate_n_s", 3000.0, "a safety limit (the slew"),
    ("controller.tension_loop.mode", "velocity", "the drives' mode"),
    ("controller.law", "acat", "the anti-swing law"),
    ("controller.rate_hz", 100.0, "the loop's rate"),
    ("controller.stop_ramp_s", 2.0, "the safe stop's ramp"),
    ("controller.assist.enabled", False, "a mode (tension assist on or off)"),
    ("winch.torque_limit_n_m", 8.0, "a winch or drive setting"),
    ("winch.velocity_loop_bandwidth_rad_s", 200.0, "a winch or drive setting"),
    ("hal.heartbeat_timeout_s", 0.5, "the HAL"),
    ("crane.boom_length_m", 1.3, "the crane geometry"),
    ("sensors.load_cell.noise_std", 0.4, "a sensor setting"),
    ("daemon.record", False, "the daemon's set-up"),
    ("name", "other", "not the controller's tuning"),
]


def test_the_same_rig_reloads() -> None:
    assert reload_problem(RIG, RIG.model_copy()) == ""


@pytest.mark.parametrize(("dotted", "value"), TUNING, ids=[t[0] for t in TUNING])
def test_tuning_reloads(dotted: str, value: Any) -> None:
    new = _with(RIG, dotted, value)
    assert new != RIG
    assert reload_problem(RIG, new) == ""


@pytest.mark.parametrize(("dotted", "value", "why"), RESTART, ids=[r[0] for r in RESTART])
def test_restart_keys_are_refused_by_path_with_the_reason(
    dotted: str, value: Any, why: str
) -> None:
    problem = reload_problem(RIG, _with(RIG, dotted, value))
    assert problem.startswith(f"{dotted}: {why}"), problem
    assert problem.endswith("; restart for this change")


def test_all_tuning_at_once_reloads() -> None:
    new = RIG
    for dotted, value in TUNING:
        new = _with(new, dotted, value)
    assert reload_problem(RIG, new) == ""


def test_the_first_restart_key_in_schema_order_is_named() -> None:
    new = _with(_with(RIG, "controller.limits.t_max_n", 280.0), "winch.torque_limit_n_m", 8.0)
    new = _with(new, "controller.hold.stiffness_n_m", 700.0)
    assert reload_problem(RIG, new).startswith(
        "winch.torque_limit_n_m: "
    )  # winch before controller


def test_a_plant_added_or_removed_needs_a_restart() -> None:
    with_plant = _with(RIG, "plant", {"scenario": "push"})
    assert reload_problem(RIG, with_plant).startswith("plant: the emulated plant")
    assert reload_problem(with_plant, RIG).startswith("plant: the emulated plant")


def test_every_restart_only_key_exists_in_the_schema() -> None:
    dump = Rig().model_dump()
    paths = set(changed_keys(dump, {key: None for key in dump}))  # top-level keys only
    paths |= set(changed_keys(dump["controller"], {}, "controller."))
    for section in ("limits", "tension_loop", "assist", "mpc"):
        paths |= set(changed_keys(dump["controller"][section], {}, f"controller.{section}."))
    for key in RESTART_ONLY:
        assert key in paths or any(p.startswith(f"{key}.") for p in paths), key


@pytest.mark.parametrize(
    ("dotted", "value"),
    [(d, v) for d, v in TUNING] + [(d, v) for d, v, _ in RESTART],
    ids=[t[0] for t in TUNING] + [r[0] for r in RESTART],
)
def test_refuses_at_least_what_the_daemon_refuses_today(dotted: str, value: Any) -> None:
    new = _with(RIG, dotted, value)
    if _daemon_rule_before(RIG, new):
        assert reload_problem(RIG, new)
