"""Sweep files and their expansion into validated, self-contained runs."""

from __future__ import annotations

from pathlib import Path

import pytest
from shipped_config import RIG_FILE, SWEEPS

from ppcdm_ctrl.cli.tune_command import check_metric_names
from ppcdm_ctrl.model.config_loader import ConfigError
from ppcdm_ctrl.tools.sweep_plan import plan
from ppcdm_ctrl.tools.sweep_spec import load_sweep


def write(tmp_path: Path, body: str, name: str = "sweep.yaml") -> Path:
    """A sweep file on the shipped rig: *body* after its ``kind`` and ``rig`` lines."""
    path = tmp_path / name
    path.write_text(f"kind: sweep\nrig: {RIG_FILE}\n{body}", encoding="utf-8")
    return path


def test_the_shipped_sweep_has_200_validated_runs(rig_file):
    path = SWEEPS / "hold-gains.yaml"
    sweep, rig_path = load_sweep(path)
    assert rig_path == rig_file
    tasks = plan(sweep, path, rig_path)
    assert len(tasks) == 200
    assert len({t.run_id for t in tasks}) == 200
    assert len({t.setting_id for t in tasks}) == 25
    stiffness = sorted({t.rig["controller"]["hold"]["stiffness_n_m"] for t in tasks})
    assert stiffness == [200.0, 400.0, 600.0, 800.0, 1000.0]
    assert {t.scenario["duration_s"] for t in tasks} == {20.0}
    assert {t.scenario["seed"] for t in tasks} == {1, 2}
    assert {t.law for t in tasks} == {"hold"}


def test_run_ids_depend_on_every_input_and_nothing_else(tmp_path):
    body = (
        "parameters:\n  controller.hold.damping_n_s_m: [100, 150]\n"
        "  scenario.initial.theta_x_deg: [0.0, 2.0]\n"
        "scenarios: [table4-5deg]\nseeds: [1, 2]\nduration_s: 2\n"
    )
    a = plan(*_load(write(tmp_path, body, "a.yaml")))
    b = plan(*_load(write(tmp_path, body, "b.yaml")))
    assert [t.run_id for t in a] == [t.run_id for t in b]  # same inputs, same ids: resumable
    assert len({t.run_id for t in a}) == 8
    assert len({t.setting_id for t in a}) == 4  # damping x initial swing
    scenario_swing = {t.scenario["initial"]["theta_x_deg"] for t in a}
    assert scenario_swing == {0.0, 2.0}
    c = plan(*_load(write(tmp_path, body.replace("duration_s: 2", "duration_s: 3"), "c.yaml")))
    assert not {t.run_id for t in a} & {t.run_id for t in c}


def _load(path):
    sweep, rig = load_sweep(path)
    return sweep, path, rig


def test_a_range_and_a_log_range(tmp_path):
    body = (
        "parameters:\n  controller.hold.stiffness_n_m: {from: 100, to: 10000, num: 3, scale: log}\n"
        "  controller.hold.damping_n_s_m: {from: 50, to: 150, num: 3}\n"
        "scenarios: [table4-5deg]\n"
    )
    sweep, _ = load_sweep(write(tmp_path, body))
    grid = sweep.grid()
    assert grid["controller.hold.stiffness_n_m"] == pytest.approx([100.0, 1000.0, 10000.0])
    assert grid["controller.hold.damping_n_s_m"] == [50.0, 100.0, 150.0]


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("scenarios: []\n", r"scenarios: value \[\] is not allowed"),
        ("scenarios: [push, push]\n", "repeats a scenario"),
        ("scenarios: [push]\nseeds: [1, 1]\n", "repeats a seed"),
        ("scenarios: [push]\nparameters: {a..b: [1]}\n", "not a dotted key path"),
        ("scenarios: [push]\nparameters: {x: []}\n", "give at least one value"),
        (
            "scenarios: [push]\nparameters: {x: {from: 0, to: 1, num: 3, scale: log}}\n",
            "a log range needs",
        ),
        ("scenarios: [push]\nobjective: {goal: up}\n", "objective.goal: value 'up'"),
        ("scenarios: [push]\nwhatever: 1\n", "whatever: unknown key"),
        ("scenarios: [push]\nparameters: {x: [600, 600.0]}\n", "repeats a value"),
        ("scenarios: [push]\nparameters: {x: {from: 1, to: 1, num: 3}}\n", "repeats a value"),
    ],
)
def test_bad_sweep_files_name_the_key(tmp_path, body, message):
    with pytest.raises(ConfigError, match=message):
        load_sweep(write(tmp_path, body))


def test_bad_combinations_fail_before_anything_runs(tmp_path):
    out_of_range = write(
        tmp_path, "parameters: {controller.hold.stiffness_n_m: [600, -1]}\nscenarios: [push]\n"
    )
    with pytest.raises(ConfigError) as err:
        plan(*_load(out_of_range))
    assert "controller.hold.stiffness_n_m=-1" in str(err.value)
    assert "controller.hold.stiffness_n_m: value -1" in str(err.value)
    unknown = write(tmp_path, "parameters: {controller.hold.stiff: [1]}\nscenarios: [push]\n")
    with pytest.raises(ConfigError, match=r"controller\.hold\.stiff: unknown key"):
        plan(*_load(unknown))
    bad_law = write(tmp_path, "law: magic\nscenarios: [push]\n")
    with pytest.raises(ConfigError, match="law: value 'magic'"):
        plan(*_load(bad_law))
    no_scenario = write(tmp_path, "scenarios: [no-such-scenario]\n")
    with pytest.raises(ConfigError, match="no-such-scenario"):
        plan(*_load(no_scenario))
    window = write(tmp_path, "scenarios: [push]\nduration_s: 0.001\n")
    with pytest.raises(ConfigError, match="duration_s"):
        plan(*_load(window))


def test_metric_names_are_checked(tmp_path):
    path = write(
        tmp_path,
        "scenarios: [push]\nobjective: {metric: swing}\nconstraints: {peak: {max: 1}}\n",
    )
    sweep, _ = load_sweep(path)
    with pytest.raises(ConfigError) as err:
        check_metric_names(sweep, path)
    assert "objective.metric: 'swing' is not a run figure" in str(err.value)
    assert "constraints.peak: 'peak' is not a run figure" in str(err.value)


def test_a_scenario_file_next_to_the_sweep_is_found_from_anywhere(tmp_path, monkeypatch):
    (tmp_path / "mine.yaml").write_text(
        "kind: scenario\nname: mine\nduration_s: 2\nship: {model: still}\n"
    )
    path = write(tmp_path, "scenarios: [mine.yaml]\n")
    monkeypatch.chdir("/")
    tasks = plan(*_load(path))
    assert [t.scenario["name"] for t in tasks] == ["mine"]


def test_values_distinct_as_numbers_stay_distinct_runs(tmp_path):
    body = (
        "parameters: {controller.hold.stiffness_n_m: [600, 600.0000000000001]}\nscenarios: [push]\n"
    )
    sweep, _ = load_sweep(write(tmp_path, body))
    assert len(sweep.grid()["controller.hold.stiffness_n_m"]) == 2  # distinct as numbers
    tasks = plan(*_load(write(tmp_path, body)))
    assert len({t.run_id for t in tasks}) == 2  # and as runs: nothing merged
