"""``ppcdm sim``: JSON and table output, the CSV record, --seed/--duration overrides, bad
arguments, and every standard scenario running. Runs are short (<= 2 s simulated)."""

from __future__ import annotations

import csv
import itertools
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ppcdm_ctrl.cli.main import EXIT_BAD_INPUT, EXIT_OK, main
from sim_plant.scenario import standard_scenarios

REPO = Path(__file__).resolve().parents[3]
STANDARD = [
    "table4-5deg",
    "table4-10deg",
    "sea-state-1",
    "sea-state-2",
    "sea-state-3",
    "regular-waves",
    "regular-sway",
    "push",
    "free-swing",
    "hoist-and-slew",
]
CSV_REQUIRED = [
    "t_s",
    "roll_deg",
    "pitch_deg",
    "theta_x_deg",
    "theta_y_deg",
    "x_deck_m",
    "y_deck_m",
    "z_deck_m",
    "L1_m",
    "L2_m",
    "L3_m",
    "T1_N",
    "T2_N",
    "T3_N",
    "T_lift_N",
]
METRIC_KEYS = ["theta_x_range_deg", "theta_y_range_deg", "swing_space_cm2"]
TABLE_LABELS = [
    "theta_x range [deg]",
    "theta_y range [deg]",
    "theta_x RMS [deg]",
    "theta_y RMS [deg]",
    "swing space [cm^2]",
    "lifting cable T [N]",
]
DT_S = 0.001  # physics_dt_s of every standard scenario


def _cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def _sim_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict:
    rc, out, err = _cli(capsys, "sim", *argv, "--json")
    assert rc == EXIT_OK, err
    assert "Traceback" not in err
    lines = out.splitlines()
    assert len(lines) == 1, out  # one JSON object, nothing else on stdout
    doc = json.loads(lines[0])
    assert isinstance(doc, dict)
    return doc


def _read_csv(path: Path) -> tuple[list[str], list[dict[str, float]]]:
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        rows = [{k: float(v) for k, v in row.items()} for row in reader]
        return list(reader.fieldnames or []), rows


def _check_free_swing_2s(doc: dict) -> None:
    assert doc["scenario"] == "free-swing"
    assert doc["controller"] == "none"
    m = doc["metrics"]
    for key in METRIC_KEYS:
        assert key in m
    assert not [k for k in m if k.startswith("eta_")]  # no baseline, no reductions
    assert "baseline" not in doc
    # Released at rest from theta = (5, 10) deg on a still ship: it swings through +-initial.
    assert m["theta_y_range_deg"] == pytest.approx([-10.0, 10.0], abs=0.05)
    assert m["theta_x_range_deg"] == pytest.approx([-5.0, 5.0], abs=0.05)
    assert m["theta_y_range_deg"][1] == pytest.approx(10.0, abs=1e-9)  # the initial sample
    assert m["roll_range_deg"] == [0.0, 0.0]
    assert m["pitch_range_deg"] == [0.0, 0.0]
    assert m["duration_s"] == pytest.approx(2.0)
    assert m["lifting_cable_slack"] is False
    # Swing space is pi/4 dx dy of the deck-plane path (eq. 55).
    dx = m["x_deck_range_cm"][1] - m["x_deck_range_cm"][0]
    dy = m["y_deck_range_cm"][1] - m["y_deck_range_cm"][0]
    assert m["swing_space_cm2"] == pytest.approx(math.pi / 4 * dx * dy, rel=1e-9)
    assert m["swing_space_cm2"] > 100.0
    # The lifting cable carries about the weight (20 kg * 9.81), a bit more at the bottom.
    lo, hi = m["lift_tension_range_n"]
    assert 150.0 < lo < 196.2 < hi < 250.0


# --- JSON ----------------------------------------------------------------------------------


def test_sim_json_in_process(capsys: pytest.CaptureFixture[str]) -> None:
    doc = _sim_json(capsys, "free-swing", "--duration", "2", "--controller", "none")
    _check_free_swing_2s(doc)


def _ppcdm_command() -> list[str]:
    script = Path(sys.executable).parent / "ppcdm"
    return [str(script)] if script.exists() else [sys.executable, "-m", "ppcdm_ctrl.cli"]


def test_sim_json_as_a_real_process(tmp_path: Path) -> None:
    proc = subprocess.run(
        [*_ppcdm_command(), "sim", "free-swing", "--duration", "2", "--json"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,  # the standard scenarios and rig do not depend on the working directory
    )
    assert proc.returncode == EXIT_OK, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stderr == ""  # no progress bar with --json
    lines = proc.stdout.splitlines()
    assert len(lines) == 1
    _check_free_swing_2s(json.loads(lines[0]))


def test_json_has_no_nan(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = _cli(capsys, "sim", "push", "--duration", "0.5", "--json")
    assert rc == EXIT_OK
    json.loads(out, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))


# --- CSV -----------------------------------------------------------------------------------


def test_out_csv_one_row_per_step(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "run.csv"
    doc = _sim_json(capsys, "free-swing", "--duration", "2", "--out", str(path))
    header, rows = _read_csv(path)
    for col in CSV_REQUIRED:
        assert col in header
    assert len(rows) == round(2.0 / DT_S) + 1
    t = [r["t_s"] for r in rows]
    assert t[0] == 0.0
    assert t[-1] == pytest.approx(2.0, abs=1e-9)
    assert all(b - a == pytest.approx(DT_S, abs=1e-9) for a, b in itertools.pairwise(t))
    first = rows[0]
    assert first["theta_x_deg"] == pytest.approx(5.0)
    assert first["theta_y_deg"] == pytest.approx(10.0)
    # The CSV and the metrics describe the same run.
    m = doc["metrics"]
    ty = [r["theta_y_deg"] for r in rows]
    assert [min(ty), max(ty)] == pytest.approx(m["theta_y_range_deg"], abs=1e-6)
    lift = [r["T_lift_N"] for r in rows]
    assert [min(lift), max(lift)] == pytest.approx(m["lift_tension_range_n"], rel=1e-6)
    # Cables detached (controller none): no anti-swing tension; still ship.
    assert all(r["T1_N"] == r["T2_N"] == r["T3_N"] == 0.0 for r in rows)
    assert all(r["roll_deg"] == r["pitch_deg"] == 0.0 for r in rows)


def test_out_csv_with_table_says_where(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "table-run.csv"
    rc, out, err = _cli(capsys, "sim", "table4-5deg", "--duration", "0.25", "--out", str(path))
    assert rc == EXIT_OK, err
    assert f"wrote {path}" in out
    _, rows = _read_csv(path)
    assert len(rows) == 251
    assert max(abs(r["roll_deg"]) for r in rows) > 0.0  # the platform moves


# --- overrides -----------------------------------------------------------------------------


def test_seed_changes_sea_state_and_reproduces(capsys: pytest.CaptureFixture[str]) -> None:
    a = _sim_json(capsys, "sea-state-1", "--duration", "1", "--seed", "3")["metrics"]
    b = _sim_json(capsys, "sea-state-1", "--duration", "1", "--seed", "3")["metrics"]
    c = _sim_json(capsys, "sea-state-1", "--duration", "1", "--seed", "4")["metrics"]
    default = _sim_json(capsys, "sea-state-1", "--duration", "1")["metrics"]
    assert a == b
    assert a["roll_range_deg"] != c["roll_range_deg"]
    assert a["theta_x_range_deg"] != c["theta_x_range_deg"]
    assert a["roll_range_deg"] != default["roll_range_deg"]


def test_seed_is_reported_in_the_table(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = _cli(capsys, "sim", "sea-state-1", "--duration", "0.2", "--seed", "7")
    assert rc == EXIT_OK
    assert out.splitlines()[0] == "scenario sea-state-1: 0.2 s, seed 7"


@pytest.mark.parametrize("duration", ["0.5", "1.25"])
def test_duration_is_honoured(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, duration: str
) -> None:
    path = tmp_path / "d.csv"
    doc = _sim_json(capsys, "push", "--duration", duration, "--out", str(path))
    assert doc["metrics"]["duration_s"] == pytest.approx(float(duration))
    _, rows = _read_csv(path)
    assert len(rows) == round(float(duration) / DT_S) + 1
    assert rows[-1]["t_s"] == pytest.approx(float(duration), abs=1e-9)


# --- bad arguments -------------------------------------------------------------------------


def test_unknown_scenario_exits_2_and_lists_names(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = _cli(capsys, "sim", "sea-state-9", "--duration", "1")
    assert rc == EXIT_BAD_INPUT
    assert out == ""
    assert "Traceback" not in err
    assert err.startswith("sea-state-9: no such scenario; standard scenarios: ")
    for name in STANDARD:
        assert name in err


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["--duration", "-1"], "argument --duration: '-1' must be > 0"),
        (["--duration", "0"], "argument --duration: '0' must be > 0"),
        (["--duration", "abc"], "argument --duration: 'abc' is not a number"),
        (["--seed", "-1"], "argument --seed: '-1' must be >= 0"),
        (["--seed", "1.5"], "argument --seed: '1.5' is not an integer"),
        (["--controller", "bogus"], "argument --controller: invalid choice: 'bogus'"),
        (["--frobnicate"], "unrecognized arguments: --frobnicate"),
    ],
    ids=[
        "duration-negative",
        "duration-zero",
        "duration-not-a-number",
        "seed-negative",
        "seed-float",
        "controller",
        "unknown-option",
    ],
)
def test_bad_argument_is_argparse_exit_2(
    capsys: pytest.CaptureFixture[str], argv: list[str], fragment: str
) -> None:
    with pytest.raises(SystemExit) as info:
        main(["sim", "free-swing", *argv])
    assert info.value.code == EXIT_BAD_INPUT
    out, err = capsys.readouterr()
    assert out == ""
    assert err.startswith("usage: ppcdm")
    assert fragment in err
    assert "Traceback" not in err


def test_sim_needs_a_scenario(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["sim"])
    assert info.value.code == EXIT_BAD_INPUT
    assert "scenario" in capsys.readouterr().err


# --- the table -----------------------------------------------------------------------------


def test_table_output_has_the_metric_labels(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = _cli(capsys, "sim", "free-swing", "--duration", "1")
    assert rc == EXIT_OK, err
    lines = out.splitlines()
    assert lines[0] == "scenario free-swing: 1 s, seed 1"
    assert lines[1].split() == ["none"]  # one column per run
    for label in TABLE_LABELS:
        assert any(line.startswith(label) for line in lines), label
    row = next(line for line in lines if line.startswith("theta_y range [deg]"))
    assert "[-10.00, 10.00]" in row
    assert "SLACK" not in out
    assert "{" not in out  # not JSON


# --- every standard scenario ---------------------------------------------------------------


def test_standard_names() -> None:
    assert standard_scenarios() == sorted(STANDARD)


@pytest.mark.parametrize("name", STANDARD)
def test_every_standard_scenario_runs_1s(capsys: pytest.CaptureFixture[str], name: str) -> None:
    doc = _sim_json(capsys, name, "--duration", "1")
    assert doc["scenario"] == name
    m = doc["metrics"]
    assert m["duration_s"] == pytest.approx(1.0)
    for key in ("theta_x_range_deg", "theta_y_range_deg"):
        lo, hi = m[key]
        assert math.isfinite(lo) and math.isfinite(hi) and lo <= hi
        assert lo > -60.0 and hi < 60.0
    assert math.isfinite(m["swing_space_cm2"]) and m["swing_space_cm2"] >= 0.0
    assert m["lifting_cable_slack"] is False
    assert m["max_constraint_error_m"] < 1e-6


# --- known gaps (strict xfail: they flip to failures when fixed, then drop the mark) --------


def test_duration_below_metrics_window_exits_2(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    path = tmp_path / "window.yaml"
    path.write_text("kind: scenario\nname: w\nduration_s: 10\nmetrics_from_s: 5\n")
    rc, _, err = _cli(capsys, "sim", str(path), "--duration", "1")
    assert rc == EXIT_BAD_INPUT
    assert "duration" in err


def test_duration_above_limit_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = _cli(capsys, "sim", "free-swing", "--duration", "40000")
    assert rc == EXIT_BAD_INPUT
    assert "36000" in err


def test_duration_below_one_step_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, _ = _cli(capsys, "sim", "free-swing", "--duration", "0.0001")
    assert rc == EXIT_BAD_INPUT


def test_out_unwritable_exits_non_zero(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "no-such-dir" / "run.csv"
    rc, _, err = _cli(capsys, "sim", "free-swing", "--duration", "0.1", "--out", str(path))
    assert rc != EXIT_OK
    assert str(path) in err


# --- check-config refuses what hangs, crashes or silently changes the rig ---------------------


def _billion_laughs() -> str:
    text = 'kind: rig\na: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]\n'
    for prev, cur in zip("abcdefgh", "bcdefghi", strict=True):
        text += f"{cur}: &{cur} [{', '.join([f'*{prev}'] * 9)}]\n"
    return text + "name: *i\n"  # in a validated key: pydantic's error walked the 10**9 items


def test_check_config_refuses_a_repeated_section(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    path = tmp_path / "rig.yaml"
    path.write_text((REPO / "config" / "rig.yaml").read_text(encoding="utf-8") + "controller: {}\n")
    rc, out, err = _cli(capsys, "check-config", str(path))
    assert rc == EXIT_BAD_INPUT and out == ""
    assert f"{path}: line " in err and "key 'controller' given twice" in err


def test_check_config_refuses_a_rig_run_cannot_start(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """``kind: rig`` alone passed check-config; ``ppcdm run`` then died in the backend factory."""
    path = tmp_path / "bare.yaml"
    path.write_text("kind: rig\n")
    rc, out, err = _cli(capsys, "check-config", str(path))
    assert rc == EXIT_BAD_INPUT and out == ""
    assert err.startswith(f"{path}: hal.backend: value 'sim-direct' needs a plant section")


def test_check_config_loads_the_scenario_a_plant_names(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    demo = (REPO / "config" / "demo.yaml").read_text(encoding="utf-8")
    assert "scenario: table4-5deg" in demo
    path = tmp_path / "demo.yaml"
    path.write_text(demo.replace("scenario: table4-5deg", "scenario: no-such-scenario"))
    rc, out, err = _cli(capsys, "check-config", str(path))
    assert rc == EXIT_BAD_INPUT and out == ""
    assert err.startswith(f"{path}: plant.scenario: no-such-scenario: no such scenario")


def test_check_config_refuses_a_fifo(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    fifo = tmp_path / "rig.yaml"
    os.mkfifo(fifo)
    rc, _, err = _cli(capsys, "check-config", str(fifo))  # used to block on open
    assert rc == EXIT_BAD_INPUT
    assert err.strip() == f"{fifo}: is a FIFO (named pipe), not a regular file: not read"


def test_check_config_refuses_a_billion_laughs_as_a_real_process(tmp_path: Path) -> None:
    """It hung; the timeout is a hang detector (the refusal takes milliseconds after start-up)."""
    path = tmp_path / "lol.yaml"
    path.write_text(_billion_laughs())
    proc = subprocess.run(
        [*_ppcdm_command(), "check-config", str(path), "/dev/zero"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == EXIT_BAD_INPUT
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    lines = proc.stderr.splitlines()
    assert len(lines) == 2
    assert lines[0].startswith(f"{path}: line ") and "with the aliases expanded" in lines[0]
    assert lines[1] == "/dev/zero: is a character device, not a regular file: not read"
