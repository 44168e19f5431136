"""The figures of one run (``run_model.RunData``) for the report's metrics table: the paper's
metrics (docs/model.md, metrics) and the rig's safety figures, from whatever series it holds."""

from __future__ import annotations

import numpy as np

from ppcdm_ctrl.control.supervisor import State
from ppcdm_ctrl.tools.analysis.run_model import CABLES, DEG, RunData


def _state_name(code: int) -> str:
    """A recorded supervisor state by name (its number when it is no state of this version)."""
    try:
        return State(code).name
    except ValueError:
        return str(code)


def _finite(a: np.ndarray) -> np.ndarray:
    return a[np.isfinite(a)]


def _range(a: np.ndarray, scale: float = 1.0) -> list[float]:
    return [float(np.min(a)) * scale, float(np.max(a)) * scale]


def compute_metrics(run: RunData) -> dict[str, object]:
    """The paper's metrics (docs/model.md, metrics) and the safety figures of a run, from its data.

    Angle ranges, peak-to-peak and RMS (deg), swing space pi/4 dx dy (cm^2) of the deck-plane
    path, cable tension min/max, lifting-cable tension range and its maximum over the weight,
    ship motion ranges and, for recordings, the supervisor states seen. Keys as ``ppcdm sim``'s.
    A recording's are over the whole recording; those keys prefixed ``active_`` again over its
    ACTIVE ticks only (the anti-swing law in control, as the daemon's own summary).
    """
    m: dict[str, object] = {"duration_s": float(run.t_s[-1] - run.t_s[0])}
    m["samples"] = len(run.t_s)
    everything = np.ones(len(run.t_s), dtype=bool)
    m.update(_window_metrics(run, everything))
    for key, name in (("roll", "roll_rad"), ("pitch", "pitch_rad")):
        a = _finite(run.series.get(name, np.empty(0)))
        if a.size:
            m[f"{key}_range_deg"] = _range(a, 1 / DEG)
    for i in CABLES:
        for name, key in ((f"L{i}_m", f"L{i}_range_m"), (f"L{i}_rate_m_s", f"L{i}_rate_range_m_s")):
            a = _finite(run.series.get(name, np.empty(0)))
            if a.size:
                m[key] = _range(a)
    if run.has("state"):
        st = run.series["state"]
        ok = np.isfinite(st)
        codes = [int(v) for v in dict.fromkeys(st[ok].astype(int).tolist())]
        m["supervisor_states"] = [_state_name(c) for c in codes]
        active = ok & (st == State.ACTIVE)
        if len(run.t_s) > 1:
            dt = np.diff(run.t_s, append=run.t_s[-1])
            dt = np.minimum(dt, 10.0 * float(np.median(dt[:-1])))  # not the gaps between files
            m["time_active_s"] = float(np.sum(dt[active]))
        if active.sum() >= 2:
            m.update({f"active_{k}": v for k, v in _window_metrics(run, active).items()})
    for name, key in (("latency_s", "latency_max_ms"), ("compute_s", "compute_max_ms")):
        a = _finite(run.series.get(name, np.empty(0)))
        if a.size:
            m[key] = float(np.max(a)) * 1000.0
    return m


def _window_metrics(run: RunData, rows: np.ndarray) -> dict[str, object]:
    """Swing, swing space and tension metrics over the ticks where *rows* is true."""
    m: dict[str, object] = {}

    def series(name: str) -> np.ndarray:
        return run.series.get(name, np.full(len(rows), np.nan))[rows]

    for ax in ("x", "y"):
        a = _finite(series(f"theta_{ax}_rad")) / DEG
        if a.size:
            m[f"theta_{ax}_range_deg"] = _range(a)
            m[f"theta_{ax}_pp_deg"] = float(np.ptp(a))
            m[f"theta_{ax}_rms_deg"] = float(np.sqrt(np.mean(a**2)))
    x, y = series("x_deck_m"), series("y_deck_m")
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.any():
        m["x_deck_range_cm"] = _range(x[ok], 100.0)
        m["y_deck_range_cm"] = _range(y[ok], 100.0)
        try:
            from sim_plant.metrics import swing_space_cm2
        except ImportError:  # pragma: no cover - the simulator is not installed everywhere
            pass
        else:
            m["swing_space_cm2"] = swing_space_cm2(x[ok], y[ok])
    if all(run.has(f"T{i}_N") for i in CABLES) and run.controller != "none":
        t = _finite(np.concatenate([series(f"T{i}_N") for i in CABLES]))
        if t.size:
            m["cable_tension_min_n"] = float(np.min(t))
            m["cable_tension_max_n"] = float(np.max(t))
    lift = _finite(series("T_lift_N"))
    if lift.size:
        m["lift_tension_range_n"] = _range(lift)
        if run.weight_n:
            m["lift_tension_over_weight_max"] = float(np.max(lift) / run.weight_n)
    return m
