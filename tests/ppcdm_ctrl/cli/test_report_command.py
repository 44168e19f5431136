"""``ppcdm report`` end to end: a short ``ppcdm sim --compare --out`` run (CSV, sidecar and the
baseline without PP-PCDM), its report (every PNG, the page referring to each and holding the
metrics), a synthetic recording with a subset of the columns (the page says what it could not
draw and why), bad input (exit 2 naming the file) and a light import for the CLI."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ppcdm_ctrl.cli.main import EXIT_BAD_INPUT, EXIT_OK, main
from ppcdm_ctrl.recording.writer import Recorder
from ppcdm_ctrl.tools.analysis.html_page import format_value

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
FIGURES = ["swing_angles", "payload_path", "cables", "lift_tension", "ship_motion"]


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """table4-5deg for 3 s, hold against none; returns the controlled run's CSV."""
    out = tmp_path_factory.mktemp("sim") / "x.csv"
    argv = ["sim", "table4-5deg", "--controller", "hold", "--duration", "3", "--compare"]
    assert main([*argv, "--out", str(out), "--json"]) == EXIT_OK
    return out


@pytest.fixture(scope="module")
def sim_report(sim_run: Path, tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("report")
    proc = subprocess.run(
        [sys.executable, "-m", "ppcdm_ctrl.cli", "report", str(sim_run), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    return out, proc


def _meta(csv_path: Path) -> dict:
    return json.loads(csv_path.with_suffix(".meta.json").read_text(encoding="utf-8"))


def test_sim_out_writes_meta_and_baseline(sim_run: Path) -> None:
    meta = _meta(sim_run)
    assert meta["source"] == "ppcdm sim"
    assert meta["scenario"] == "table4-5deg"
    assert meta["controller"] == "hold"
    assert meta["seed"] == 1
    assert meta["duration_s"] == 3.0
    assert meta["weight_n"] == pytest.approx(20.0 * 9.81)
    assert meta["baseline"] == "x-none.csv"
    assert 0.5 < meta["metrics"]["eta_space"] <= 1.0  # reductions against the baseline
    base = sim_run.with_name("x-none.csv")
    assert len(base.read_text(encoding="utf-8").splitlines()) == 3002  # header + 1 kHz rows
    base_meta = _meta(base)
    assert base_meta["controller"] == "none"
    assert "baseline" not in base_meta
    assert base_meta["metrics"]["swing_space_cm2"] > meta["metrics"]["swing_space_cm2"]
    json.dumps(meta, allow_nan=False)  # finite-only JSON


def test_sim_table_output_says_every_file_written(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "y.csv"
    rc = main(["sim", "free-swing", "--duration", "0.2", "--compare", "--out", str(out)])
    assert rc == EXIT_OK
    text = capsys.readouterr().out
    for name in ("y.csv", "y.meta.json"):
        assert f"wrote {tmp_path / name}" in text
    assert _meta(out)["controller"] == "none"  # --controller none: no separate baseline
    assert "baseline" not in _meta(out)
    assert not (tmp_path / "y-none.csv").exists()


def test_report_of_a_sim_run_draws_every_figure(sim_report) -> None:
    out, proc = sim_report
    assert proc.returncode == EXIT_OK, proc.stderr
    printed = proc.stdout.split()
    for name in FIGURES:
        png = out / f"{name}.png"
        assert str(png) in printed
        data = png.read_bytes()
        assert data[:8] == PNG_MAGIC
        assert len(data) > 10_000
    assert str(out / "index.html") in printed
    assert "Traceback" not in proc.stderr


def test_report_page_refers_to_each_png_and_holds_the_metrics(sim_run: Path, sim_report) -> None:
    out, _ = sim_report
    html = (out / "index.html").read_text(encoding="utf-8")
    for name in FIGURES:
        assert f'src="{name}.png"' in html
    assert "None: every figure was drawn." in html
    # both runs, the baseline added from the meta, and said so
    assert "hold (PP-PCDM)" in html and "none (without PP-PCDM)" in html
    assert "included automatically" in html
    m, base = _meta(sim_run)["metrics"], _meta(sim_run.with_name("x-none.csv"))["metrics"]
    assert f"{base['theta_x_pp_deg']:.2f}" in html
    assert f"{base['swing_space_cm2']:.2f}" in html
    assert f"{100 * m['eta_space']:.2f}" in html
    assert format_value("swing_space_cm2", m["swing_space_cm2"]) in html
    assert format_value("cable_tension_max_n", m["cable_tension_max_n"]) in html
    row = re.search(r"<tr><td>swing space[^<]*</td>(.*?)</tr>", html)
    assert row and len(re.findall("<td", row.group(1))) == 2  # one cell per run


def _recording(directory: Path) -> Path:
    """A recording with angles, hoist, cable tensions and states: no ship motion, no lifting
    cable, no cable speeds."""
    cols = ["t_s", "state", "theta_x_meas_rad", "theta_y_meas_rad", "hoist_m"]
    cols += ["T1_meas_n", "T2_meas_n", "T3_meas_n"]
    rec = Recorder(directory, cols).start()
    for k in range(600):
        t = 50.0 + k / 200.0
        state = 1.0 if k < 100 else 2.0
        a = 0.1 * np.sin(2 * np.pi * 0.5 * t)
        rec.put((t, state, a, 0.5 * a, 1.2, 20.0 + 10 * a, 15.0, 15.0 - 5 * a))
    rec.close()
    assert rec.written == 600
    return rec.files[0]


def test_report_of_a_recording_says_what_it_left_out(tmp_path: Path, capsys) -> None:
    path = _recording(tmp_path / "rec")
    out = tmp_path / "page"
    rc = main(["report", str(path), "--out", str(out), "--title", "Bench run 3"])
    stdout, stderr = capsys.readouterr()
    assert rc == EXIT_OK, stderr
    assert "not drawn: lift_tension" in stderr
    assert "not drawn: ship_motion" in stderr
    html = (out / "index.html").read_text(encoding="utf-8")
    assert "<title>Bench run 3</title>" in html
    section = html.split("<h2>Figures not drawn</h2>")[1]
    assert "Lifting-cable tension" in section and "holds no lifting-cable tension" in section
    assert "Ship motion" in section and "holds no roll or pitch" in section
    for name in ("lift_tension", "ship_motion"):
        assert not (out / f"{name}.png").exists()
        assert f'src="{name}.png"' not in html
    for name in ("swing_angles", "payload_path", "cables"):
        assert (out / f"{name}.png").read_bytes()[:8] == PNG_MAGIC
        assert f'src="{name}.png"' in html
    # the path and the lengths are derived, and the page says from what; no speeds recorded
    assert "derived: s = E + H u_S (eq. 14) from the measured angles" in html
    assert "derived: |N_i - s|" in html
    assert "no cable speed" in html
    assert "PRETENSION, ACTIVE" in html  # supervisor states seen
    assert format_value("cable_tension_max_n", 21.0) in html  # 20 + 10 a, a <= 0.1
    assert str(out / "index.html") in stdout.split()


def test_report_of_a_recording_directory(tmp_path: Path, capsys) -> None:
    _recording(tmp_path / "rec")
    rc = main(["report", str(tmp_path / "rec"), "--out", str(tmp_path / "page")])
    assert rc == EXIT_OK, capsys.readouterr().err
    assert "ticks-" in (tmp_path / "page" / "index.html").read_text(encoding="utf-8")


@pytest.mark.parametrize(
    ("name", "content", "words"),
    [
        ("nothing-here.csv", None, "no such file"),
        ("run.parquet", "PAR1", "unknown kind of run"),
        ("no-time.csv", "theta_x_deg,theta_y_deg\n1,2\n", "no t_s column"),
        ("empty.arrows", "", "holds no ticks"),
    ],
)
def test_bad_input_exits_2_naming_the_file(
    tmp_path: Path, capsys, name: str, content: str | None, words: str
) -> None:
    path = tmp_path / name
    if content is not None:
        path.write_text(content, encoding="utf-8")
    rc = main(["report", str(path), "--out", str(tmp_path / "page")])
    _, err = capsys.readouterr()
    assert rc == EXIT_BAD_INPUT
    assert str(path) in err
    assert words in err
    assert "Traceback" not in err
    assert not (tmp_path / "page").exists()  # nothing written


def test_bad_rig_for_a_recording_exits_2(tmp_path: Path, capsys) -> None:
    path = _recording(tmp_path / "rec")
    rig = tmp_path / "rig.yaml"
    rig.write_text("kind: rig\npayload: {mass_kg: -1}\n", encoding="utf-8")
    rc = main(["report", str(path), "--out", str(tmp_path / "page"), "--rig", str(rig)])
    assert rc == EXIT_BAD_INPUT
    assert str(rig) in capsys.readouterr().err


def test_out_that_is_a_file_exits_2(tmp_path: Path, capsys, sim_run: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x", encoding="utf-8")
    rc = main(["report", str(sim_run), "--out", str(blocker)])
    assert rc == EXIT_BAD_INPUT
    assert str(blocker) in capsys.readouterr().err


def test_importing_the_command_stays_light() -> None:
    code = (
        "import argparse, sys\n"
        "from ppcdm_ctrl.cli import report_command\n"
        "report_command.configure_parser(argparse.ArgumentParser())\n"
        "heavy = [m for m in ('matplotlib', 'pyarrow', 'jinja2', 'numpy') if m in sys.modules]\n"
        "print(heavy)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
