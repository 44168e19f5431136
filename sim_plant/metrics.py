"""The paper's metrics (eqs. 53-55 as docs/model.md, metrics, reads them) and safety figures.

Reductions are on peak-to-peak ranges (that is how the paper computes its numbers). Swing space
is pi/4 * dx * dy of the payload's deck-plane path relative to the deck, in cm^2: the area of the
ellipse inscribed in the bounding box.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NotRequired, SupportsFloat, TypedDict

import numpy as np

from sim_plant.observe import TRUTH_INDEX

DEG = 180.0 / math.pi
SLACK_TENSION_N = 1e-9  # a taut cable of the rig carries more than this


class Metrics(TypedDict):
    """What :func:`compute_metrics` returns: keys end in their unit; ranges are [min, max]."""

    duration_s: float
    theta_x_range_deg: list[float]
    theta_y_range_deg: list[float]
    theta_x_pp_deg: float
    theta_y_pp_deg: float
    theta_x_rms_deg: float
    theta_y_rms_deg: float
    x_deck_range_cm: list[float]
    y_deck_range_cm: list[float]
    swing_space_cm2: float
    roll_range_deg: list[float]
    pitch_range_deg: list[float]
    lift_tension_range_n: list[float]
    lift_tension_over_weight_max: float
    lifting_cable_slack: bool
    lift_slack_events: int
    lift_slack_s: float
    lift_slack_times_s: list[float]
    max_constraint_error_m: float
    L1_range_m: list[float]
    L1_rate_range_m_s: list[float]
    L2_range_m: list[float]
    L2_rate_range_m_s: list[float]
    L3_range_m: list[float]
    L3_rate_range_m_s: list[float]
    # with the cables attached only
    cable_tension_min_n: NotRequired[float]
    cable_tension_max_n: NotRequired[float]
    slack_events: NotRequired[int]


def swing_space_cm2(x_m: np.ndarray, y_m: np.ndarray) -> float:
    """pi/4 (x_max - x_min)(y_max - y_min) in cm^2 (eq. 55 as docs/model.md, metrics, reads it)."""
    dx = (float(np.max(x_m)) - float(np.min(x_m))) * 100.0
    dy = (float(np.max(y_m)) - float(np.min(y_m))) * 100.0
    return math.pi / 4.0 * dx * dy


def reduction(without: float, with_: float) -> float:
    """(without - with) / without, as a fraction (eqs. 53-55); NaN when without is 0."""
    return (without - with_) / without if without != 0.0 else float("nan")


def _range(a: np.ndarray) -> list[float]:
    return [float(np.min(a)), float(np.max(a))]


def _slack_events(tension: np.ndarray) -> int:
    """Number of times a cable goes from taut to slack."""
    slack = tension <= SLACK_TENSION_N
    return int(np.count_nonzero(slack[1:] & ~slack[:-1]))


MAX_SLACK_TIMES = 50  # slack onsets listed in the metrics; the count covers all of them


def _slack_onsets(t: np.ndarray, tension: np.ndarray) -> tuple[list[float], float]:
    """When a cable goes slack (its first sample, or a taut-to-slack step) and how long it is
    slack in all (s). For the rigid lifting rod, a tension <= 0 means the rod pushes: where a
    rope would have gone slack."""
    slack = tension <= SLACK_TENSION_N
    onset = np.flatnonzero(slack[1:] & ~slack[:-1]) + 1
    if slack[0]:
        onset = np.concatenate(([0], onset))
    dt = np.diff(t, append=t[-1])
    return [float(t[i]) for i in onset], float(np.sum(dt[slack]))


def compute_metrics(
    record: np.ndarray, weight_n: float, cables_attached: bool, t_from_s: float = 0.0
) -> Metrics:
    """Metrics of one run from its truth record (rows in TRUTH_COLUMNS order).

    Keys end in their unit; ranges are [min, max] lists.
    """
    ix = TRUTH_INDEX
    rec = record[record[:, ix["t_s"]] >= t_from_s - 1e-12]
    if len(rec) < 2:
        raise ValueError("fewer than two samples in the metrics window")
    tx = rec[:, ix["theta_x_rad"]] * DEG
    ty = rec[:, ix["theta_y_rad"]] * DEG
    t_lift = rec[:, ix["T_lift_N"]]
    lengths = rec[:, [ix["L1_m"], ix["L2_m"], ix["L3_m"]]]
    rates = rec[:, [ix["L1_rate_m_s"], ix["L2_rate_m_s"], ix["L3_rate_m_s"]]]
    lift_onsets, lift_slack_s = _slack_onsets(rec[:, ix["t_s"]], t_lift)
    out: Metrics = {
        "duration_s": float(rec[-1, ix["t_s"]] - rec[0, ix["t_s"]]),
        "theta_x_range_deg": _range(tx),
        "theta_y_range_deg": _range(ty),
        "theta_x_pp_deg": float(np.ptp(tx)),
        "theta_y_pp_deg": float(np.ptp(ty)),
        "theta_x_rms_deg": float(np.sqrt(np.mean(tx**2))),
        "theta_y_rms_deg": float(np.sqrt(np.mean(ty**2))),
        "x_deck_range_cm": [v * 100 for v in _range(rec[:, ix["x_deck_m"]])],
        "y_deck_range_cm": [v * 100 for v in _range(rec[:, ix["y_deck_m"]])],
        "swing_space_cm2": swing_space_cm2(rec[:, ix["x_deck_m"]], rec[:, ix["y_deck_m"]]),
        "roll_range_deg": _range(rec[:, ix["roll_rad"]] * DEG),
        "pitch_range_deg": _range(rec[:, ix["pitch_rad"]] * DEG),
        "lift_tension_range_n": _range(t_lift),
        "lift_tension_over_weight_max": float(np.max(t_lift) / weight_n),
        "lifting_cable_slack": bool(lift_onsets),
        "lift_slack_events": len(lift_onsets),
        "lift_slack_s": lift_slack_s,
        "lift_slack_times_s": lift_onsets[:MAX_SLACK_TIMES],
        "max_constraint_error_m": float(np.max(np.abs(rec[:, ix["constraint_m"]]))),
        "L1_range_m": _range(lengths[:, 0]),
        "L1_rate_range_m_s": _range(rates[:, 0]),
        "L2_range_m": _range(lengths[:, 1]),
        "L2_rate_range_m_s": _range(rates[:, 1]),
        "L3_range_m": _range(lengths[:, 2]),
        "L3_rate_range_m_s": _range(rates[:, 2]),
    }
    if cables_attached:
        tensions = rec[:, [ix["T1_N"], ix["T2_N"], ix["T3_N"]]]
        out["cable_tension_min_n"] = float(np.min(tensions))
        out["cable_tension_max_n"] = float(np.max(tensions))
        out["slack_events"] = sum(_slack_events(tensions[:, i]) for i in range(3))
    return out


def add_reductions(
    baseline: Mapping[str, object], controlled: dict[str, object]
) -> dict[str, object]:
    """Add eta_theta_x, eta_theta_y and eta_space (fractions) of *controlled* against *baseline*."""
    for eta, key in (
        ("eta_theta_x", "theta_x_pp_deg"),
        ("eta_theta_y", "theta_y_pp_deg"),
        ("eta_space", "swing_space_cm2"),
    ):
        controlled[eta] = reduction(_number(baseline, key), _number(controlled, key))
    return controlled


def _number(metrics: Mapping[str, object], key: str) -> float:
    """*key* of *metrics* as a float.

    :raises TypeError: the value is no number (names the key and the value).
    """
    value = metrics[key]
    if not isinstance(value, SupportsFloat):
        raise TypeError(f"metric {key!r}: {value!r} is no number")
    return float(value)
