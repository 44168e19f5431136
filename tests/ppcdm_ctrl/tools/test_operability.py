"""``ppcdm operability``: the grid of sea states, its verdicts, the heat map and the table."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from ppcdm_ctrl.cli.main import EXIT_BAD_INPUT, EXIT_OK, main
from ppcdm_ctrl.tools.operability_map import HS_KEY, TP_KEY, build_grid, format_table
from ppcdm_ctrl.tools.sweep_results import Setting


def setting(hs: float, tp: float, worst: float, problems=()) -> Setting:
    runs = [{"theta_max_abs_deg": worst / 2}, {"theta_max_abs_deg": worst}]
    return Setting(f"{hs}-{tp}", {HS_KEY: hs, TP_KEY: tp}, runs, problems=list(problems))


def test_cells_take_the_worst_run_and_an_unsafe_run_fails_the_cell():
    settings = [
        setting(1.0, 5.0, 0.2),
        setting(1.0, 9.0, 0.9),
        setting(3.0, 5.0, 1.5),
        setting(3.0, 9.0, 0.1, problems=["sea seed 1: ended SAFE (cable slack)"]),
    ]
    grid = build_grid(settings, [1.0, 3.0], [5.0, 9.0], "theta_max_abs_deg", 1.0)
    assert grid.value.tolist() == [[0.2, 0.9], [1.5, 0.1]]
    assert grid.operable.tolist() == [[True, True], [False, False]]
    text = format_table(grid)
    assert "2 of 4 sea states operable" in text
    assert text.splitlines()[3].split()[-2:] == ["0.1", "FAIL"]
    assert text.splitlines()[3].split()[2:4] == ["1.5", "NO"]


def test_a_cell_whose_runs_are_missing_says_so_rather_than_unsafe():
    lost = Setting(
        "x", {HS_KEY: 1.0, TP_KEY: 5.0}, [], problems=["1 of 1 runs missing"], expected=1
    )
    grid = build_grid([lost, setting(1.0, 9.0, 0.2)], [1.0], [5.0, 9.0], "theta_max_abs_deg", 1.0)
    assert grid.ran.tolist() == [[False, True]]
    text = format_table(grid)
    assert text.splitlines()[2].split()[-2:] == ["0.2", "ok"]
    assert text.splitlines()[2].split()[2:4] == ["nan", "--"]
    assert "1 sea states not (fully) run: no verdict yet" in text


def test_a_cell_without_figures_is_not_operable():
    grid = build_grid([setting(1.0, 5.0, math.nan)], [1.0], [5.0], "theta_max_abs_deg", 1.0)
    assert np.isnan(grid.value[0, 0]) and not grid.operable[0, 0]


def test_the_command_runs_the_grid_and_writes_map_and_table(tmp_path, capsys):
    rc = main(
        ["operability", "--hs", "1,4", "--tp", "6,12", "--duration", "12", "--settle", "4",
         "--limit", "0.05", "--workers", "2", "--out", str(tmp_path)]
    )  # fmt: skip
    out = capsys.readouterr().out
    assert rc == EXIT_OK
    assert "2 Hs x 2 Tp x 1 seeds = 4 runs of 12 s" in out
    rows = list(csv.DictReader((tmp_path / "operability.csv").open()))
    assert [(float(r["hs_m"]), float(r["tp_s"])) for r in rows] == [
        (1.0, 6.0), (1.0, 12.0), (4.0, 6.0), (4.0, 12.0)
    ]  # fmt: skip
    worst = {
        (float(r["hs_m"]), float(r["tp_s"])): float(r["worst_theta_max_abs_deg"]) for r in rows
    }
    assert all(0 < v < 5 for v in worst.values())
    # the ship rolls in proportion to Hs: the residual swing grows with it at each period
    assert worst[(4.0, 6.0)] > worst[(1.0, 6.0)] and worst[(4.0, 12.0)] > worst[(1.0, 12.0)]
    for r in rows:  # the verdict follows the limit
        assert (r["operable"] == "True") == (float(r["worst_theta_max_abs_deg"]) <= 0.05)
    assert (tmp_path / "operability.png").read_bytes()[:4] == b"\x89PNG"
    # every run had the ship on the sea's steady-state motion (the default --ship-start)
    runs = list(csv.DictReader((tmp_path / "results.csv").open()))
    assert len(runs) == 4 and {r["param:scenario.ship.start"] for r in runs} == {"steady"}


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--hs", "1,x"], "--hs: '1,x' is not a comma-separated list"),
        (["--tp", "5,5"], "--tp: '5,5': give distinct values"),
        (["--scenario", "push"], "ship.model: the operability map needs a 'waves' ship"),
        (["--metric", "swing"], "'swing' is not a run figure"),
        (["--tp", "1"], "ship.peak_period_s: value 1.0 is not allowed"),
        (["--workers", "0"], "--workers: value 0 is not allowed"),
    ],
)
def test_bad_options_are_named(tmp_path, capsys, args, message):
    assert main(["operability", "--out", str(tmp_path), *args]) == EXIT_BAD_INPUT
    assert message in capsys.readouterr().err
