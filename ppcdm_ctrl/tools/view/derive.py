"""What the page shows, from one stream row: the row's channels in display units and what the
row implies with the rig's geometry (the payload's deck-plane position, the cable lengths, the
cables' measured speeds), in the view's process, never the daemon's."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ppcdm_ctrl.control.supervisor import State
from ppcdm_ctrl.model.geometry import ArmGeometry, crane_points
from ppcdm_ctrl.model.params import Rig

CABLES = (1, 2, 3)


def _num(x: Any) -> float:
    return float(x) if isinstance(x, int | float) else math.nan


def _out(x: float, scale: float = 1.0) -> float | None:
    """A finite number for JSON, else None."""
    return x * scale if math.isfinite(x) else None


def state_name(value: Any) -> str:
    """The supervisor state a row's ``state`` column holds (its enum value as a float)."""
    try:
        return State(int(value)).name
    except (TypeError, ValueError):
        return "?"


class RowReader:
    """Turns the stream's rows (``hello["columns"]`` order) into the page's tick messages."""

    def __init__(self, columns: Sequence[str], rig: Rig) -> None:
        self.index = {name: i for i, name in enumerate(columns)}
        self.rig = rig
        self.geometry = ArmGeometry.from_params(rig.crane)
        self.drum_radius_m = rig.winch.drum_radius_m
        self._prev: tuple[float, list[float]] | None = None  # winch time, drum angles

    @classmethod
    def from_hello(cls, hello: Mapping[str, Any]) -> RowReader:
        return cls(hello["columns"], Rig.model_validate(hello["rig"]))

    def get(self, row: Sequence[Any], name: str) -> float:
        i = self.index.get(name)
        return _num(row[i]) if i is not None and i < len(row) else math.nan

    def text(self, row: Sequence[Any], name: str) -> str:
        i = self.index.get(name)
        value = row[i] if i is not None and i < len(row) else ""
        return value if isinstance(value, str) else ""

    def tick(self, message: Mapping[str, Any]) -> dict:
        """The page's message for one stream ``tick``."""
        row = message["v"]
        g = self.get
        deg = math.degrees(1.0)
        tx, ty = g(row, "theta_x_meas_rad"), g(row, "theta_y_meas_rad")
        slew, luff, hoist = g(row, "slew_rad"), g(row, "luff_rad"), g(row, "hoist_m")
        c = self.rig.crane
        slew = slew if math.isfinite(slew) else c.slew_rad
        luff = luff if math.isfinite(luff) else c.luff_rad
        hoist = hoist if math.isfinite(hoist) else self.rig.payload.hoist_length_m
        x = y = math.nan
        lengths = [math.nan] * 3
        if math.isfinite(tx) and math.isfinite(ty):
            e, n1, n2, n3 = crane_points(self.geometry, slew, luff)
            u = np.array((math.sin(tx), math.cos(tx) * math.sin(ty), -math.cos(tx) * math.cos(ty)))
            s = e + hoist * u  # eq. 14: the payload in the ship frame
            x, y = float(s[0]), float(s[1])
            lengths = [float(np.linalg.norm(tip - s)) for tip in (n1, n2, n3)]
        return {
            "type": "tick",
            "t_s": message.get("t_s"),
            "wall_s": message.get("wall_s"),
            "state": state_name(g(row, "state")),
            "theta_deg": [_out(tx, deg), _out(ty, deg)],
            "theta_est_deg": [
                _out(g(row, "theta_x_est_rad"), deg),
                _out(g(row, "theta_y_est_rad"), deg),
            ],
            "tension_n": [_out(g(row, f"T{i}_meas_n")) for i in CABLES],
            "target_n": [_out(g(row, f"T{i}_target_n")) for i in CABLES],
            "lift_n": _out(g(row, "T_lift_meas_n")),
            "deck_cm": [_out(x, 100.0), _out(y, 100.0)],
            "length_m": [_out(v) for v in lengths],
            "speed_m_s": self._speeds(row),
            "speed_cmd_m_s": [_out(g(row, f"v{i}_cmd_m_s")) for i in CABLES],
            "roll_deg": _out(g(row, "roll_rad"), deg),
            "pitch_deg": _out(g(row, "pitch_rad"), deg),
            "hoist_m": _out(hoist),
            "drives_ok": g(row, "drives_ok") == 1.0,
            "drive_fault": self.text(row, "drive_fault"),
            "sensor_fault": self.text(row, "sensor_fault"),
        }

    def _speeds(self, row: Sequence[Any]) -> list[float | None]:
        """r dphi/dt between this row and the previous one (None at the first)."""
        t = self.get(row, "winch_t_s")
        drums = [self.get(row, f"drum{i}_rad") for i in CABLES]
        prev, self._prev = self._prev, (t, drums)
        if prev is None or not (math.isfinite(t) and math.isfinite(prev[0])) or t <= prev[0]:
            return [None] * 3
        dt = t - prev[0]
        return [
            _out(self.drum_radius_m * (a - b) / dt) for a, b in zip(drums, prev[1], strict=True)
        ]


def page_config(hello: Mapping[str, Any], read_only: bool) -> dict:
    """The page's fixed facts of a run: limits, weight, rates, who may command."""
    rig = Rig.model_validate(hello["rig"])
    lim = rig.controller.limits
    return {
        "type": "config",
        "run_id": hello.get("run_id", ""),
        "rig_name": rig.name,
        "rate_hz": hello.get("rate_hz"),
        "stream_hz": hello.get("stream_hz"),
        "law": rig.controller.law,
        "t_min_n": lim.t_min_n,
        "t_max_n": lim.t_max_n,
        "t_pre_n": lim.t_pre_n,
        "max_swing_deg": lim.max_swing_deg,
        "max_ship_angle_deg": lim.max_ship_angle_deg,
        "max_cable_speed_m_s": lim.max_cable_speed_m_s,
        "weight_n": rig.weight_n,
        "lift_fraction": lim.lift_fraction,
        "read_only": read_only,
    }
