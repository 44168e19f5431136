"""``ppcdm tune`` end to end on a local two-worker Dask cluster: tables, ranking, the Pareto
figure, the overlay, resuming an interrupted sweep, and a cluster reached by its address."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from ppcdm_ctrl.cli.main import EXIT_BAD_INPUT, EXIT_OK, main
from ppcdm_ctrl.model.params import load_rig
from ppcdm_ctrl.tools.sweep_executor import local_cluster
from ppcdm_ctrl.tools.sweep_plan import plan
from ppcdm_ctrl.tools.sweep_spec import load_sweep
from ppcdm_ctrl.tools.sweep_worker import METRIC_COLUMNS, run_task

SWEEP = """kind: sweep
name: tiny
rig: {rig_file}
law: hold
parameters:
  controller.hold.stiffness_n_m: [300.0, 900.0]
  controller.hold.damping_n_s_m: [60.0, 150.0]
scenarios: [table4-5deg]
seeds: [1]
duration_s: 3.0
constraints: {{cable_tension_max_n: {{max: 300.0}}}}
"""


def _sweep(rig_file: Path) -> str:
    """SWEEP on the shipped rig file."""
    return SWEEP.format(rig_file=rig_file)


@pytest.fixture(scope="module")
def swept(tmp_path_factory, rig_file):
    """One sweep of 4 runs on 2 local workers, shared by the tests below."""
    tmp = tmp_path_factory.mktemp("tune")
    path = tmp / "tiny.yaml"
    path.write_text(_sweep(rig_file))
    out = tmp / "out"
    rc = main(["tune", str(path), "--out", str(out), "--workers", "2"])
    return path, out, rc


def test_a_sweep_writes_every_result(swept, capsys):
    path, out, rc = swept
    assert rc == EXIT_OK
    table = pq.read_table(out / "results.parquet").to_pylist()
    assert len(table) == 4
    assert {r["param:controller.hold.stiffness_n_m"] for r in table} == {300.0, 900.0}
    for r in table:
        assert r["error"] == "" and r["safe_end"] and r["state_end"] == "ACTIVE"
        assert 0 < r["swing_space_cm2"] < 50 and 0 < r["cable_tension_max_n"] < 300
        assert set(METRIC_COLUMNS) <= set(r)
    assert (out / "results.csv").read_text().count("\n") == 5
    assert (out / "pareto.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    copy = out / "sweep.yaml"  # the resolved copy plans the very same runs, from anywhere
    ids = [t.run_id for t in plan(*load_sweep(path)[:1], path, load_sweep(path)[1])]
    assert [t.run_id for t in plan(load_sweep(copy)[0], copy, load_sweep(copy)[1])] == ids
    settings = (out / "settings.csv").read_text().splitlines()
    assert len(settings) == 5 and settings[1].startswith("1,")


def test_the_best_setting_is_the_lowest_mean_swing_and_loads_as_an_overlay(swept, rig):
    _, out, _ = swept
    table = pq.read_table(out / "results.parquet").to_pylist()
    best_row = min(table, key=lambda r: r["swing_space_cm2"])
    best = load_rig(out / "best.yaml")
    assert best.controller.hold.stiffness_n_m == best_row["param:controller.hold.stiffness_n_m"]
    assert best.controller.hold.damping_n_s_m == best_row["param:controller.hold.damping_n_s_m"]
    assert best.crane == rig.crane
    assert main(["check-config", str(out / "best.yaml")]) == EXIT_OK


def test_the_worker_row_is_the_in_process_run(swept):
    """The cluster's figures are exactly what the same task gives in this process."""
    path, out, _ = swept
    sweep, rig_path = load_sweep(path)
    task = plan(sweep, path, rig_path)[0]
    here = run_task(task)
    stiffness = "param:controller.hold.stiffness_n_m"
    damping = "param:controller.hold.damping_n_s_m"
    there = next(
        r
        for r in pq.read_table(out / "results.parquet").to_pylist()
        if (r[stiffness], r[damping]) == (here[stiffness], here[damping])
    )
    for key in set(METRIC_COLUMNS) - {"wall_s", "realtime_factor"}:
        assert here[key] == there[key], key


def test_an_interrupted_sweep_resumes_without_redoing_runs(swept, capsys):
    path, out, _ = swept
    journal = out / "runs.jsonl"
    lines = journal.read_text().splitlines()
    journal.write_text(lines[0] + "\n" + lines[1][: len(lines[1]) // 2])  # a crash mid-line
    capsys.readouterr()
    assert main(["tune", str(path), "--out", str(out), "--workers", "2"]) == EXIT_OK
    text = capsys.readouterr()
    assert "throughput: 3 runs" in text.out and "1 runs resumed from the journal" in text.out
    assert "torn" in text.err
    before = {json.loads(x)["run_id"]: json.loads(x) for x in lines}
    after = {r["run_id"]: r for r in pq.read_table(out / "results.parquet").to_pylist()}
    assert set(after) == set(before)
    for run_id, row in before.items():
        assert after[run_id]["swing_space_cm2"] == row["swing_space_cm2"]
    assert main(["tune", str(out / "sweep.yaml"), "--out", str(out), "--workers", "2"]) == EXIT_OK
    assert "all 4 runs were already in" in capsys.readouterr().out


def test_a_cluster_by_its_scheduler_address(swept, tmp_path, capsys):
    path, out, _ = swept
    with local_cluster(2) as cluster:
        rc = main(
            ["tune", str(path), "--out", str(tmp_path), "--scheduler", cluster.scheduler_address]
        )
    assert rc == EXIT_OK
    assert "on 2 workers" in capsys.readouterr().out
    a = {
        r["run_id"]: r["swing_space_cm2"]
        for r in pq.read_table(out / "results.parquet").to_pylist()
    }
    b = {
        r["run_id"]: r["swing_space_cm2"]
        for r in pq.read_table(tmp_path / "results.parquet").to_pylist()
    }
    assert a == b


def test_bad_options_and_files(tmp_path, capsys, rig_file):
    assert main(["tune", str(tmp_path / "none.yaml")]) == EXIT_BAD_INPUT
    assert "none.yaml: file not found" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text(_sweep(rig_file).replace("cable_tension_max_n: {max", "peak: {max"))
    assert main(["tune", str(bad)]) == EXIT_BAD_INPUT
    assert "constraints.peak: 'peak' is not a run figure" in capsys.readouterr().err
    assert main(["tune", str(bad), "--workers", "0"]) == EXIT_BAD_INPUT
    assert "--workers: value 0" in capsys.readouterr().err


def test_a_run_the_plant_cannot_simulate_is_a_row_not_a_crash(tmp_path, capsys, rig_file):
    """Hoisting 0.6 m in on a 0.6 m hoist cable fails in the plant, after a good run."""
    (tmp_path / "hoist-in.yaml").write_text(
        "kind: scenario\nname: hoist-in\nduration_s: 3.0\n"
        "ship: {model: regular, amplitude_deg: 5.0, period_s: 5.0}\n"
        "crane_motion: {hoist: [{start_s: 0.5, duration_s: 1.0, delta: -0.6}]}\n"
    )
    path = tmp_path / "err.yaml"
    path.write_text(
        f"kind: sweep\nname: err\nrig: {rig_file}\nlaw: hold\n"
        "parameters: {payload.hoist_length_m: [1.2, 0.6]}\n"
        "scenarios: [hoist-in.yaml]\nduration_s: 3.0\n"
    )
    out = tmp_path / "out"
    assert main(["tune", str(path), "--out", str(out), "--workers", "1"]) == EXIT_OK
    rows = {
        r["param:payload.hoist_length_m"]: r
        for r in pq.read_table(out / "results.parquet").to_pylist()
    }
    assert rows[1.2]["error"] == "" and rows[1.2]["safe_end"] is True
    assert rows[0.6]["error"].startswith("plant: ") and rows[0.6]["safe_end"] is None
    assert rows[0.6]["swing_space_cm2"] is None
    text = capsys.readouterr().out
    assert "1 of 2 settings acceptable" in text
    best = load_rig(out / "best.yaml")
    assert best.payload.hoist_length_m == 1.2
