"""The paper's metrics (docs/model.md) and the safety figures (sim_plant/metrics.py), and the
determinism of a recorded run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ppcdm_ctrl.model.params import Rig
from sim_plant.metrics import (
    add_reductions,
    compute_metrics,
    reduction,
    swing_space_cm2,
)
from sim_plant.observe import N_TRUTH, TRUTH_INDEX
from sim_plant.run import run_scenario
from sim_plant.scenario import Scenario, load_scenario

WEIGHT = 20.0 * 9.81


def _record(n: int, **columns: np.ndarray) -> np.ndarray:
    """A synthetic truth record: t at 1 ms, T_lift = weight, the given columns, the rest 0."""
    rec = np.zeros((n, N_TRUTH))
    rec[:, TRUTH_INDEX["t_s"]] = np.arange(n) * 1e-3
    rec[:, TRUTH_INDEX["T_lift_N"]] = WEIGHT
    for name, values in columns.items():
        rec[:, TRUTH_INDEX[name]] = values
    return rec


# ------------------------------------------------------------------ the paper's arithmetic


def test_swing_space_of_the_paper_figure_9() -> None:
    """Fig. 9: x 36.61 + 40.68 = 77.29 cm, y 40.37 + 39.32 = 79.69 cm → π/4·Δx·Δy."""
    x = np.array([-0.3661, 0.4068, 0.0])
    y = np.array([-0.4037, 0.3932, 0.1])
    s = swing_space_cm2(x, y)
    assert s == pytest.approx(math.pi / 4 * 77.29 * 79.69, rel=1e-12)
    assert s == pytest.approx(4837.5, abs=0.05)
    assert abs(s - 4836) / 4836 < 5e-4  # the paper's figure, 0.03 % off


def test_swing_space_of_the_5deg_experiment() -> None:
    s = swing_space_cm2(np.array([0.0, 0.2652]), np.array([-0.1, 0.1427]))
    assert s == pytest.approx(505.5, abs=0.05)
    assert abs(s - 506.5) / 506.5 < 0.0025  # the paper's Table 5 value


def test_swing_space_is_the_inscribed_ellipse_of_a_circular_path() -> None:
    """A circle of radius 0.1 m: its bounding box's inscribed ellipse is the circle, π r²."""
    phi = np.linspace(0, 2 * np.pi, 100001)
    s = swing_space_cm2(0.3 + 0.1 * np.cos(phi), -0.2 + 0.1 * np.sin(phi))
    assert s == pytest.approx(math.pi * 10.0**2, rel=1e-8)


@pytest.mark.parametrize(
    ("without", "with_", "paper"),
    [
        (13.94, 4.67, 0.6650),  # Table 5, 5°: θx peak-to-peak
        (15.24, 6.28, 0.5879),  # 5°: θy
        (506.5, 44.6, 0.9119),  # 5°: swing space
        (23.62, 7.93, 0.6643),  # 10°: θx
        (28.34, 11.77, 0.5847),  # 10°: θy (the text; Table 5 prints 58.79 %)
        (1583.7, 141.9, 0.9104),  # 10°: swing space
    ],
)
def test_reductions_of_table_5(without: float, with_: float, paper: float) -> None:
    assert reduction(without, with_) == pytest.approx(paper, abs=6e-5)


def test_reduction_of_a_zero_baseline_is_nan() -> None:
    assert math.isnan(reduction(0.0, 1.0))


def test_reductions_are_on_peak_to_peak_ranges() -> None:
    """Baseline θ in [−10°, 30°] (p-p 40°), controlled in [−5°, 3°] (p-p 8°): η = 0.8.

    On maxima it would be (30 − 3)/30 = 0.9; on |max| (30 − 5)/30 = 0.833.
    """
    n = 1000
    ramp = np.linspace(0.0, 1.0, n)
    base = _record(
        n,
        theta_x_rad=np.radians(-10 + 40 * ramp),
        theta_y_rad=np.radians(20 * np.sin(6 * ramp)),
        x_deck_m=-0.2 + 0.6 * ramp,
        y_deck_m=0.1 * np.sin(9 * ramp),
    )
    ctrl = _record(
        n,
        theta_x_rad=np.radians(-5 + 8 * ramp),
        theta_y_rad=np.radians(2 * np.sin(6 * ramp)),
        x_deck_m=0.5 - 0.06 * ramp,
        y_deck_m=0.05 * np.sin(9 * ramp),
    )
    m_base = compute_metrics(base, WEIGHT, cables_attached=False)
    m_ctrl = add_reductions(m_base, compute_metrics(ctrl, WEIGHT, cables_attached=True))
    assert m_base["theta_x_pp_deg"] == pytest.approx(40.0)
    assert m_base["theta_x_range_deg"] == pytest.approx([-10.0, 30.0])
    assert m_ctrl["eta_theta_x"] == pytest.approx(0.8)
    sy_base = np.ptp(20 * np.sin(6 * ramp))
    assert m_ctrl["eta_theta_y"] == pytest.approx(1 - np.ptp(2 * np.sin(6 * ramp)) / sy_base)
    space_base = math.pi / 4 * 60.0 * 100 * np.ptp(0.1 * np.sin(9 * ramp))
    space_ctrl = math.pi / 4 * 6.0 * 100 * np.ptp(0.05 * np.sin(9 * ramp))
    assert m_base["swing_space_cm2"] == pytest.approx(space_base)
    assert m_ctrl["eta_space"] == pytest.approx(1 - space_ctrl / space_base)


def test_metrics_window_starts_at_t_from() -> None:
    n = 3001
    t = np.arange(n) * 1e-3
    theta = np.where(t < 1.0, np.radians(50.0), np.radians(np.sin(20 * t)))
    rec = _record(n, theta_y_rad=theta)
    m_all = compute_metrics(rec, WEIGHT, cables_attached=False)
    m_late = compute_metrics(rec, WEIGHT, cables_attached=False, t_from_s=1.0)
    assert m_all["theta_y_range_deg"][1] == pytest.approx(50.0)
    assert m_late["theta_y_pp_deg"] == pytest.approx(2.0, abs=1e-4)
    assert m_late["duration_s"] == pytest.approx(2.0)


# ------------------------------------------------------------------------ safety figures


def test_slack_events_count_taut_to_slack_transitions() -> None:
    t1 = np.array([10, 10, 0, 0, 10, 0, 10, 10, 10], dtype=float)  # 2 events
    t2 = np.array([0, 5, 5, 5, 5, 5, 5, 5, 0], dtype=float)  # starts slack: 1 event (at the end)
    t3 = np.full(9, 7.0)  # never
    rec = _record(9, T1_N=t1, T2_N=t2, T3_N=t3)
    m = compute_metrics(rec, WEIGHT, cables_attached=True)
    assert m["slack_events"] == 3
    assert m["cable_tension_min_n"] == 0.0
    assert m["cable_tension_max_n"] == 10.0
    # a tension of a micro-newton is taut; exactly 0 and 1e-12 are slack
    rec = _record(4, T1_N=np.array([1e-6, 1e-12, 1e-6, 0.0]), T2_N=np.ones(4), T3_N=np.ones(4))
    assert compute_metrics(rec, WEIGHT, cables_attached=True)["slack_events"] == 2
    # without cables there is nothing to count
    assert "slack_events" not in compute_metrics(rec, WEIGHT, cables_attached=False)


def test_lifting_cable_slack_flag() -> None:
    n = 100
    taut = _record(n, T_lift_N=np.linspace(150.0, 250.0, n))
    m = compute_metrics(taut, WEIGHT, cables_attached=False)
    assert m["lifting_cable_slack"] is False
    assert m["lift_tension_range_n"] == pytest.approx([150.0, 250.0])
    assert m["lift_tension_over_weight_max"] == pytest.approx(250.0 / WEIGHT)
    pushing = _record(n, T_lift_N=np.linspace(150.0, -0.5, n))
    assert compute_metrics(pushing, WEIGHT, cables_attached=False)["lifting_cable_slack"] is True


def test_max_constraint_error_is_absolute() -> None:
    rec = _record(5, constraint_m=np.array([0.0, 1e-9, -3e-7, 2e-8, 0.0]))
    assert compute_metrics(rec, WEIGHT, False)["max_constraint_error_m"] == pytest.approx(3e-7)


def test_a_free_swing_run_has_the_physical_figures() -> None:
    """A recorded 10° free swing (H = 1): θy p-p 20°, deck-plane y range 2 H sin 10°, the
    lifting cable between m g cos 10° and m g (3 − 2 cos 10°), never slack."""
    sc = Scenario.model_validate(
        {"name": "swing", "duration_s": 3.0, "initial": {"theta_y_deg": 10.0}}
    )
    m = run_scenario(Rig(), sc).metrics
    assert m["theta_y_pp_deg"] == pytest.approx(20.0, abs=1e-3)
    assert m["theta_x_pp_deg"] == pytest.approx(0.0, abs=1e-9)
    dy = 2 * math.sin(math.radians(10.0)) * 100
    assert m["y_deck_range_cm"][1] - m["y_deck_range_cm"][0] == pytest.approx(dy, abs=1e-3)
    low, high = m["lift_tension_range_n"]
    c = math.cos(math.radians(10.0))
    assert low == pytest.approx(WEIGHT * c, rel=1e-5)
    assert high == pytest.approx(WEIGHT * (3 - 2 * c), rel=1e-5)
    assert m["lifting_cable_slack"] is False
    assert m["max_constraint_error_m"] < 1e-6


# --------------------------------------------------------------------------- determinism


def _short(name: str, seed: int | None = None, duration: float = 2.0) -> Scenario:
    data = load_scenario(name).model_dump()
    data["duration_s"] = duration
    data["metrics_from_s"] = 0.0
    if seed is not None:
        data["seed"] = seed
    return Scenario.model_validate(data)


@pytest.mark.parametrize("name", ["table4-5deg", "sea-state-2"])
def test_same_seed_gives_an_identical_record(name: str) -> None:
    a = run_scenario(Rig(), _short(name))
    b = run_scenario(Rig(), _short(name))
    assert np.array_equal(a.record, b.record)
    assert a.metrics == b.metrics


def test_another_seed_gives_another_sea() -> None:
    a = run_scenario(Rig(), _short("sea-state-2", seed=1))
    b = run_scenario(Rig(), _short("sea-state-2", seed=2))
    assert a.record.shape == b.record.shape
    roll = TRUTH_INDEX["roll_rad"]
    assert np.array_equal(a.record[:, TRUTH_INDEX["t_s"]], b.record[:, TRUTH_INDEX["t_s"]])
    assert np.max(np.abs(a.record[:, roll] - b.record[:, roll])) > 1e-5
    assert not np.array_equal(a.record, b.record)
