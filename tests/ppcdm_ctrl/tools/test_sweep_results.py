"""Ranking, acceptability, the Pareto front and the journal, on rows made up for the test."""

from __future__ import annotations

import json

import pytest

from ppcdm_ctrl.tools.sweep_journal import Journal
from ppcdm_ctrl.tools.sweep_plan import RunTask
from ppcdm_ctrl.tools.sweep_results import settings_of, write_settings, write_table
from ppcdm_ctrl.tools.sweep_spec import Sweep


def sweep(**extra) -> Sweep:
    return Sweep.model_validate({"scenarios": ["a", "b"], **extra})


def task(setting: str, scenario: str, k: float) -> RunTask:
    return RunTask(f"{setting}-{scenario}", setting, {"k": k}, scenario, 1, "hold", {}, {})


def row(t: RunTask, space: float, peak: float, **extra) -> dict:
    return {
        "run_id": t.run_id,
        "setting_id": t.setting_id,
        "scenario": t.scenario_name,
        "seed": t.seed,
        "swing_space_cm2": space,
        "cable_tension_max_n": peak,
        "slack_events": 0,
        "safe_end": True,
        "state_end": "ACTIVE",
        "error": "",
        **extra,
    }


def test_ranking_front_and_verdicts():
    tasks = [
        task(s, sc, k)
        for s, k in (("A", 1.0), ("B", 2.0), ("C", 3.0), ("D", 4.0))
        for sc in ("a", "b")
    ]
    t = {x.run_id: x for x in tasks}
    rows = {
        # A: least swing, highest tension; B: middle; C: dominated by B; D: best but slack
        "A-a": row(t["A-a"], 1.0, 250.0),
        "A-b": row(t["A-b"], 3.0, 240.0),
        "B-a": row(t["B-a"], 4.0, 150.0),
        "B-b": row(t["B-b"], 4.0, 160.0),
        "C-a": row(t["C-a"], 5.0, 170.0),
        "C-b": row(t["C-b"], 5.0, 150.0),
        "D-a": row(t["D-a"], 0.1, 100.0, slack_events=2),
        "D-b": row(t["D-b"], 0.1, 100.0),
    }
    settings, ordered = settings_of(tasks, rows, sweep())
    assert [s.setting_id for s in settings] == ["A", "B", "C", "D"]
    assert settings[0].objective == pytest.approx(2.0)  # mean over a and b
    assert (settings[0].pareto_x, settings[0].pareto_y) == (2.0, 250.0)  # mean x, max y
    assert [s.on_front for s in settings] == [True, True, False, False]
    assert not settings[3].acceptable and "2 slack events" in settings[3].problems[0]
    assert len(ordered) == 8


def test_constraints_missing_runs_errors_and_unsafe_ends():
    tasks = [task(s, sc, 1.0) for s in ("A", "B", "C", "D") for sc in ("a", "b")]
    t = {x.run_id: x for x in tasks}
    rows = {
        "A-a": row(t["A-a"], 1.0, 290.0),
        "A-b": row(t["A-b"], 1.0, 310.0),
        "B-a": row(t["B-a"], 2.0, 100.0),  # B-b never ran
        "C-a": row(t["C-a"], 3.0, 100.0, error="plant: diverged"),
        "C-b": row(t["C-b"], 3.0, 1),
        "D-a": row(t["D-a"], 9.0, 100.0),
        "D-b": row(t["D-b"], 9.0, 100.0),
    }
    rows["D-b"].update(safe_end=False, state_end="SAFE", cause_end="safe state after: x")
    rows["E"] = row(task("E", "a", 1.0), 0.0, 0.0)  # a row of another sweep: ignored
    s = sweep(constraints={"cable_tension_max_n": {"max": 300}}, objective={"goal": "maximise"})
    settings, ordered = settings_of(tasks, rows, s)
    why = {x.setting_id: x.problems for x in settings}
    assert why["A"] == ["b seed 1: cable_tension_max_n 310 > 300"]
    assert why["B"] == ["1 of 2 runs missing"]
    assert why["C"] == ["a seed 1: plant: diverged"]
    assert why["D"] == ["b seed 1: ended SAFE (safe state after: x)"]
    assert not any(x.acceptable for x in settings)
    assert settings[0].setting_id == "D"  # maximise: largest objective first
    assert len(ordered) == 7


def test_tables_keep_every_run_and_column(tmp_path):
    tasks = [task("A", "a", 1.0)]
    r = row(tasks[0], 1.5, 200.0, **{"param:k": 1.0, "theta_x_pp_deg": None})
    write_table([r], tmp_path)
    import pyarrow.parquet as pq

    table = pq.read_table(tmp_path / "results.parquet")
    assert table.num_rows == 1
    assert table.column_names[:6] == [
        "run_id",
        "setting_id",
        "scenario",
        "seed",
        "param:k",
        "theta_x_pp_deg",
    ]
    assert table.column("swing_space_cm2").to_pylist() == [1.5]
    settings, _ = settings_of(tasks, {r["run_id"]: r}, sweep(scenarios=["a"]))
    write_settings(settings, sweep(), tmp_path / "settings.csv")
    text = (tmp_path / "settings.csv").read_text()
    assert text.splitlines()[0].startswith("rank,setting_id,k,objective_mean_swing_space_cm2")


def test_journal_survives_a_torn_line(tmp_path, capsys):
    j = Journal(tmp_path / "runs.jsonl")
    j.append({"run_id": "a", "x": float("nan")})
    with j.path.open("a") as fh:
        fh.write('{"run_id": "b", "x": 1')  # a crash in mid-write
    rows = j.load()
    assert list(rows) == ["a"] and rows["a"]["x"] is None
    assert j.torn == 1 and "torn" in capsys.readouterr().err
    j.append({"run_id": "c"})
    assert set(Journal(j.path).load()) == {"a", "c"}  # the new row stands on its own line
    assert json.loads(j.path.read_text().splitlines()[-1]) == {"run_id": "c"}


def test_a_run_that_erred_after_good_ones_keeps_every_column_typed(tmp_path):
    """The worker's error row has no figures: nulls, not a change of type."""
    good = [row(task("A", sc, 1.0), 1.0, 100.0) for sc in ("a", "b")]
    bad = {
        **row(task("B", "a", 2.0), None, None),
        "safe_end": None,
        "slack_events": None,
        "error": "plant: diverged",
    }
    rows = [*good, bad, {**good[0], "run_id": "x", "cable_tension_max_n": float("nan")}]
    write_table(rows, tmp_path)
    import pyarrow.parquet as pq

    table = pq.read_table(tmp_path / "results.parquet")
    assert str(table.schema.field("safe_end").type) == "bool"
    assert str(table.schema.field("slack_events").type) == "int64"
    assert str(table.schema.field("swing_space_cm2").type) == "double"
    assert table.column("safe_end").to_pylist() == [True, True, None, True]
    assert table.column("cable_tension_max_n").to_pylist() == [100.0, 100.0, None, None]
    assert table.column("error").to_pylist() == ["", "", "plant: diverged", ""]


@pytest.mark.parametrize(("aggregate", "want"), [("mean", 2.0), ("max", 3.0), ("min", 1.0)])
def test_the_objective_aggregates_over_scenarios(aggregate, want):
    tasks = [task("A", sc, 1.0) for sc in ("a", "b")]
    rows = {"A-a": row(tasks[0], 1.0, 10.0), "A-b": row(tasks[1], 3.0, 20.0)}
    settings, _ = settings_of(tasks, rows, sweep(objective={"aggregate": aggregate}))
    assert settings[0].objective == want


def test_a_cluster_running_other_code_is_refused():
    from ppcdm_ctrl.tools.sweep_executor import ClusterMismatchError, check_workers_code

    class FakeClient:
        def __init__(self, answers):
            self.answers = answers

        def run(self, fn):
            assert fn.__name__ == "code_fingerprint"
            return self.answers

    check_workers_code(FakeClient({"tcp://a": "abc", "tcp://b": "abc"}), "abc")
    with pytest.raises(
        ClusterMismatchError, match=r"1 of 2 workers run other ppcdm code.*tcp://b: old"
    ):
        check_workers_code(FakeClient({"tcp://a": "abc", "tcp://b": "old"}), "abc")
