"""The report's figures from synthetic runs: every PNG written and valid, figures left out (or runs
left out of a figure) with the reason, and the drawing headless (no pyplot, no display)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ppcdm_ctrl.tools.analysis.figures import FIGURES, draw_figures
from ppcdm_ctrl.tools.analysis.run_model import RunData

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
ALL = ["swing_angles", "payload_path", "cables", "lift_tension", "ship_motion"]


def full_run(label: str = "hold (PP-PCDM)", controller: str | None = "hold") -> RunData:
    t = np.linspace(0.0, 4.0, 801)
    w = 2 * math.pi / 2.0
    s = {
        "theta_x_rad": 0.05 * np.sin(w * t),
        "theta_y_rad": 0.03 * np.cos(w * t),
        "x_deck_m": 0.05 * np.sin(w * t),
        "y_deck_m": 0.6 + 0.03 * np.cos(w * t),
        "T_lift_N": 190.0 + 5 * np.sin(w * t),
        "roll_rad": 0.08 * np.sin(w * t),
        "pitch_rad": 0.08 * np.sin(w * t),
    }
    for i in (1, 2, 3):
        s[f"L{i}_m"] = 0.5 + 0.01 * i * np.sin(w * t)
        s[f"L{i}_rate_m_s"] = 0.01 * i * w * np.cos(w * t)
        s[f"T{i}_N"] = 20.0 + i + np.sin(w * t)
    return RunData(
        label=label,
        path=Path(f"{label}.csv"),
        kind="sim",
        t_s=t,
        series=s,
        weight_n=196.2,
        controller=controller,
        metrics={"swing_space_cm2": math.pi / 4 * 10 * 6},
    )


def angles_only(label: str = "ticks-1") -> RunData:
    t = np.linspace(0.0, 2.0, 401)
    t[200:] += 5.0  # a gap: no line across it
    return RunData(
        label=label,
        path=Path(f"{label}.arrows"),
        kind="recording",
        t_s=t,
        series={"theta_x_rad": 0.1 * np.sin(t), "theta_y_rad": np.full(401, np.nan)},
        sources={"theta_x_rad": "measured (theta_x_meas_rad)"},
    )


def _png_ok(path: Path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, path
    assert len(data) > 5000, path  # a real picture, not an empty canvas


def test_every_figure_is_drawn_from_full_runs(tmp_path: Path) -> None:
    runs = [full_run("none (without PP-PCDM)", "none"), full_run()]
    results = draw_figures(runs, tmp_path)
    assert [r.name for r in results] == ALL == [f.__name__ for f in FIGURES]
    for r in results:
        assert r.omitted is None
        assert r.file == f"{r.name}.png"
        _png_ok(tmp_path / r.file)
        assert r.title and r.caption
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"{n}.png" for n in ALL)


def test_figures_no_run_can_feed_are_left_out_with_the_reason(tmp_path: Path) -> None:
    results = {r.name: r for r in draw_figures([angles_only()], tmp_path)}
    assert results["swing_angles"].file == "swing_angles.png"
    _png_ok(tmp_path / "swing_angles.png")
    for name in ("payload_path", "cables", "lift_tension", "ship_motion"):
        assert results[name].file is None
        assert results[name].omitted.startswith("ticks-1: ")
        assert not (tmp_path / f"{name}.png").exists()
    assert "payload position" in results["payload_path"].omitted
    assert "cable" in results["cables"].omitted
    assert "lifting-cable tension" in results["lift_tension"].omitted
    assert "roll or pitch" in results["ship_motion"].omitted
    # where a recording's series came from is said
    assert any("measured (theta_x_meas_rad)" in n for n in results["swing_angles"].notes)


def test_a_run_left_out_of_a_figure_is_named(tmp_path: Path) -> None:
    results = {r.name: r for r in draw_figures([full_run(), angles_only("rec")], tmp_path)}
    for name in ("payload_path", "cables", "lift_tension", "ship_motion"):
        assert results[name].file, name
        assert [n.split(":")[0] for n in results[name].left_out] == ["rec"], name
    assert results["swing_angles"].left_out == []


def test_cable_figure_marks_what_a_run_lacks(tmp_path: Path) -> None:
    run = full_run()
    for i in (1, 2, 3):
        del run.series[f"T{i}_N"]
    (res,) = [r for r in draw_figures([run], tmp_path) if r.name == "cables"]
    assert res.file
    assert any("no cable tension" in n for n in res.notes)


@pytest.mark.parametrize("draw", FIGURES, ids=lambda f: f.__name__)
def test_figures_label_their_axes(draw) -> None:
    fig, res = draw([full_run("none (without PP-PCDM)", "none"), full_run()])
    assert fig is not None
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        # columns sharing a row's scale carry the label on the first only
        ylabel = next(
            a.get_ylabel() for a in ax.get_shared_y_axes().get_siblings(ax) if a.get_ylabel()
        )
        assert "[" in ylabel, (res.name, "unit in the y label")
    bottom = fig.axes[-1]
    assert "[" in bottom.get_xlabel()
    if res.name != "payload_path":
        assert "time" in bottom.get_xlabel()
    labels = [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().texts]
    labels += [t.get_text() for leg in fig.legends for t in leg.texts]
    assert labels, res.name


def test_drawing_is_headless() -> None:
    code = (
        "import sys, tempfile\n"
        f"sys.path.insert(0, {str(Path(__file__).parent)!r})\n"
        "from test_analysis_figures import full_run\n"
        "from ppcdm_ctrl.tools.analysis.figures import draw_figures\n"
        "draw_figures([full_run()], tempfile.mkdtemp())\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
        "print('ok')\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["MPLBACKEND"] = "TkAgg"  # a GUI backend asked for: never used
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"
