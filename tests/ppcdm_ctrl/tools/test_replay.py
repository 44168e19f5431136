"""``ppcdm replay``: a real ``ppcdm run`` of the demo config (3 s, recordings rotating by size,
one SIGHUP tuning reload on the way) replays bit for bit; a changed gain, a tampered value, a
dropped row, a missing or extra file and an old recording each give the diff or the refusal
they should. Plus the recording contract the replay relies on (columns, modules hashed)."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import yaml
from daemon_harness import DEMO, REPO, STALE_AFTER_S, DaemonProcess, demo_config, write_config

from ppcdm_ctrl.cli.main import main as cli_main
from ppcdm_ctrl.control.supervisor import State
from ppcdm_ctrl.model.params import Rig
from ppcdm_ctrl.recording import format as rf
from ppcdm_ctrl.recording.writer import (
    read_recording,
    read_recording_checked,
    read_schema,
    schema_metadata,
)
from ppcdm_ctrl.runtime.daemon import RECORD_COLUMNS
from ppcdm_ctrl.tools import replay as rp

DURATION_S = 3.0
TUNED_STIFFNESS = 700.0


# --- the recording contract ------------------------------------------------------------------
def test_the_daemon_records_every_column_replay_needs():
    missing = [c for c in rf.REQUIRED_COLUMNS if c not in RECORD_COLUMNS]
    assert not missing
    assert len(set(RECORD_COLUMNS)) == len(RECORD_COLUMNS)


def test_the_hashed_modules_are_the_ones_the_controller_runs_on():
    """Every project module importing the controller loads is in the version hash (packages
    are left out: their ``__init__`` holds only the layer's docstring)."""
    code = (
        "import sys, ppcdm_ctrl.control.controller; "
        "print(' '.join(n for n, m in sys.modules.items() "
        "if n.split('.')[0] in ('ppcdm_ctrl', 'hal') and not hasattr(m, '__path__')))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO
    ).stdout.split()
    loaded = set(out)
    assert loaded <= set(rf.CONTROLLER_MODULES), loaded - set(rf.CONTROLLER_MODULES)
    assert set(rf.CONTROLLER_MODULES) <= loaded | {"ppcdm_ctrl.model.config_loader"}
    h = rf.controller_source_hash()
    assert len(h) == 64 and int(h, 16) >= 0


def test_a_bad_set_is_a_clear_error():
    meta = rf.rig_metadata(Rig())
    for item, text in [
        ("controller.hold.stifness_n_m=700", "unknown key; allowed keys here: damping_n_s_m"),
        ("controller.hold.stiffness_n_m=-1", "controller.hold.stiffness_n_m: value -1"),
        ("controller.hold.stiffness_n_m=abc", "valid number"),
        ("controller.law=pid", "controller.law"),
        ("controller.hold.stiffness_n_m.x=1", "is a value (600.0), not a section"),
    ]:
        with pytest.raises(rp.ConfigError) as exc:
            rp.rig_from_metadata(meta, rp.parse_overrides([item]))
        assert text in str(exc.value) and str(exc.value).startswith("--set: "), str(exc.value)
    with pytest.raises(rp.ConfigError, match="expected KEY=VALUE"):
        rp.parse_overrides(["stiffness"])
    rig = rp.rig_from_metadata(meta, rp.parse_overrides(["controller.hold.stiffness_n_m=700"]))
    assert rig.controller.hold.stiffness_n_m == 700.0


# --- a real run ----------------------------------------------------------------------------------
def _run_demo(tmp: Path) -> tuple[Path, str]:
    """``ppcdm run`` on the demo config for DURATION_S, a stiffness reload (SIGHUP) once ACTIVE;
    returns the recording directory and the daemon's log."""
    cfg = demo_config(
        tmp,
        duration_s=DURATION_S,
        rotate_mb=0.05,  # a new file every ~0.6 s
        can_log=False,
    )
    path = write_config(tmp / "rig.yaml", cfg)
    d = DaemonProcess(path)
    try:
        d.expect_log("PRETENSION -> ACTIVE")
        time.sleep(0.5)
        cfg["controller"]["hold"]["stiffness_n_m"] = TUNED_STIFFNESS
        write_config(path, cfg)
        d.proc.send_signal(signal.SIGHUP)
        d.expect_log("reload validated")
        rc = d.wait(60.0)
    finally:
        d.kill()
    log = d.log()
    assert rc == 0, log
    assert "recording failed" not in log and "(0 dropped)" in log, log
    return tmp / "rec", log


def _left_active_early(log: str) -> list[str]:
    """Transitions out of ACTIVE other than the run's end (duration reached): a busy machine can
    stall the demo's plant into HOLD or SAFE, and then the reload's tuning acts on nothing."""
    return [
        line
        for line in log.splitlines()
        if "ACTIVE -> " in line and "ACTIVE -> STOPPING: duration" not in line
    ]


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory) -> Path:
    """A recording the replay tests can rely on: ACTIVE from the reload to the end (the tests
    edit and compare it; they test the replay, not the daemon under load). A run that left
    ACTIVE early is made again, at most three times, and said."""
    for attempt in range(3):
        rec, log = _run_demo(tmp_path_factory.mktemp("replay-demo"))
        early = _left_active_early(log)
        if not early:
            return rec
        print(f"replay fixture: run {attempt + 1} left ACTIVE early, again: {early}")
    pytest.fail(f"three demo runs left ACTIVE before their end: {early}")


@pytest.fixture
def rec_copy(demo_run, tmp_path) -> Path:
    """A copy of the run's recording directory to change."""
    dst = tmp_path / "rec"
    shutil.copytree(demo_run, dst)
    return dst


def _files(d: Path) -> list[Path]:
    return sorted(d.glob("ticks-*.arrows"), key=lambda p: int(p.stem.rsplit("-", 1)[1]))


def _last_with_rows(files: list[Path], rows: int) -> Path:
    """The last file holding at least ``rows`` rows: the run's last file may be a short tail
    (the rotation by size can fall just before the run ends)."""
    long = [f for f in files if read_recording(f).num_rows >= rows]
    assert long, [(f.name, read_recording(f).num_rows) for f in files]
    return long[-1]


def _replay(capsys, *args: str) -> tuple[int, str, str]:
    rc = cli_main(["replay", *map(str, args)])
    out = capsys.readouterr()
    return rc, out.out, out.err


def _rewrite(path: Path, table: pa.Table) -> None:
    with pa.OSFile(str(path), "wb") as sink, pa.ipc.new_stream(sink, table.schema) as w:
        w.write_table(table)


def _set_value(path: Path, column: str, row: int, value: float) -> None:
    table = read_recording(path)
    values = table.column(column).to_numpy().copy()
    values[row] = value
    i = table.column_names.index(column)
    _rewrite(path, table.set_column(i, column, pa.array(values, pa.float64())))


def test_the_recording_carries_the_run_and_its_config(demo_run):
    files = _files(demo_run)
    assert len(files) >= 4, files  # rotated by size, and once more at the reload
    metas = [schema_metadata(read_schema(f)) for f in files]
    assert {m[rf.META_RUN_ID] for m in metas} == {metas[0][rf.META_RUN_ID]}
    assert [int(m[rf.META_FILE_SEQ]) for m in metas] == list(range(len(files)))
    tables = [read_recording(f) for f in files]
    starts = np.cumsum([0] + [t.num_rows for t in tables[:-1]])
    assert [int(m[rf.META_FIRST_ROW]) for m in metas] == starts.tolist()
    assert metas[0][rf.META_FILE_REASON] == "start"
    assert metas[0][rf.META_SOURCE] == rf.controller_source_hash()
    assert metas[0][rf.META_VERSION] == rf.package_version()
    from sim_plant.scenario import load_scenario

    base_z = load_scenario(yaml.safe_load(DEMO.read_text())["plant"]["scenario"]).base_height_m
    assert float(metas[0][rf.META_BASE_Z]) == base_z  # the demo scenario's crane base
    rigs = [Rig.model_validate(json.loads(m[rf.META_RIG])) for m in metas]
    assert rigs[0].controller.hold.stiffness_n_m == 600.0
    assert rigs[0].controller.limits.stale_after_s == STALE_AFTER_S
    # the reload: exactly one file starts at the tick it was applied, carrying the new config
    tuned = [k for k, m in enumerate(metas) if m[rf.META_FILE_REASON] == "tuning"]
    assert len(tuned) == 1, [m[rf.META_FILE_REASON] for m in metas]
    k = tuned[0]
    assert int(tables[k].column("event_flags")[0].as_py()) == rf.EVENT_TUNING
    assert all(r.controller.hold.stiffness_n_m == 600.0 for r in rigs[:k])
    assert all(r.controller.hold.stiffness_n_m == TUNED_STIFFNESS for r in rigs[k:])
    assert all(m[rf.META_FILE_REASON] == "size" for m in metas[1:k] + metas[k + 1 :])
    # events: start on the first tick, one stop request, one reload
    table = pa.concat_tables([t.replace_schema_metadata(None) for t in tables])
    ev = table.column("event_flags").to_numpy().astype(int)
    assert ev[0] == rf.EVENT_START
    assert np.count_nonzero(ev & rf.EVENT_START) == 1
    assert np.count_nonzero(ev & rf.EVENT_TUNING) == 1
    (stop,) = np.flatnonzero(ev & rf.EVENT_STOP)
    state = table.column("state").to_numpy()
    assert state[stop - 1] == State.ACTIVE and state[stop] == State.STOPPING
    t = table.column("t_s").to_numpy()
    assert t[stop] - t[0] == pytest.approx(DURATION_S, abs=0.02)
    # the tick's inputs: its index, dt (the wake-up to wake-up time the loop gave it)
    np.testing.assert_array_equal(table.column("tick").to_numpy(), np.arange(table.num_rows))
    dt = table.column("dt_s").to_numpy()
    np.testing.assert_allclose(dt[1:], np.diff(t), rtol=0, atol=1e-12)
    active = state == State.ACTIVE
    for c in ("swing_t_s", "load_t_s", "ship_t_s", "crane_t_s", "winch_t_s", "drum1_rad"):
        v = table.column(c).to_numpy()
        assert np.all(np.isfinite(v[active])), c
    for c in ("swing_t_s", "load_t_s", "ship_t_s", "crane_t_s"):  # sampled before the tick
        v = table.column(c).to_numpy()
        assert np.all(v[active] <= t[active]), c
    assert np.all(table.column("drives_ok").to_numpy()[active] == 1.0)
    assert set(table.column("drive_fault").to_pylist()) == {""}
    assert np.all(table.column("mode").to_numpy()[active] == 10.0)  # cyclic torque
    assert np.all(table.column("enable").to_numpy()[active] == 1.0)
    assert state[-1] == State.IDLE  # the last tick ends the stop ramp (the daemon then
    # disables the drives outside the loop)


def test_replay_of_the_run_is_identical(demo_run, capsys):
    rc, out, err = _replay(capsys, demo_run)
    assert rc == 0, out + err
    lines = out.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("replay: identical: "), out
    assert "1 tuning reload(s) applied" in out and " exact" in out
    assert "the same as this one" in out
    rc, out, _ = _replay(capsys, demo_run, "--json")
    doc = json.loads(out)
    assert rc == 0 and doc["identical"] and doc["ticks_differing"] == 0
    assert doc["tunings_applied"] == 1 and doc["version"]["same_source"]
    assert [(tr["from"], tr["to"]) for tr in doc["replayed_transitions"]] == [
        ("IDLE", "PRETENSION"),
        ("PRETENSION", "ACTIVE"),
        ("ACTIVE", "STOPPING"),
        ("STOPPING", "IDLE"),
    ]
    # the files named one by one, in any order, are the same run
    rc, out, _ = _replay(capsys, *reversed(_files(demo_run)))
    assert rc == 0, out


def test_replay_with_a_changed_gain_differs_and_says_where(demo_run, capsys):
    rc, out, _ = _replay(capsys, demo_run, "--set", "controller.hold.damping_n_s_m=200")
    assert rc == 1, out
    assert (
        out.startswith("replay: DIFFERENT: ") and "--set controller.hold.damping_n_s_m=200" in out
    )
    for column in ("torque1_n_m", "T1_target_n", "Fx_demand_n"):
        assert column in out, out
    rc, out, _ = _replay(capsys, demo_run, "--set", "controller.hold.damping_n_s_m=200", "--json")
    doc = json.loads(out)
    assert rc == 1 and not doc["identical"] and doc["ticks_differing"] > 100
    first = doc["first_difference"]
    table = pa.concat_tables([read_recording(f) for f in _files(demo_run)])
    state = table.column("state").to_numpy()
    assert state[first["row"]] == State.ACTIVE  # the law's gain acts from ACTIVE on
    assert "torque1_n_m" in first["columns"]
    assert doc["columns"]["torque1_n_m"]["max_abs_diff"] > 0
    assert doc["columns"]["enable"]["ticks_differing"] == 0
    # a bad key or value: exit 2, the key named
    rc, _, err = _replay(capsys, demo_run, "--set", "controller.hold.damping=200")
    assert rc == 2 and "controller.hold.damping: unknown key" in err, err
    rc, _, err = _replay(capsys, demo_run, "--set", "controller.hold.damping_n_s_m=-5")
    assert rc == 2 and "controller.hold.damping_n_s_m: value -5 is not allowed" in err, err


def test_a_tampered_command_is_found_at_its_tick_and_column(rec_copy, capsys):
    files = _files(rec_copy)
    target = files[1]
    first_row = int(schema_metadata(read_schema(target))[rf.META_FIRST_ROW])
    original = read_recording(target).column("torque2_n_m")[10].as_py()
    _set_value(target, "torque2_n_m", 10, original + 1e-9)
    row = first_row + 10
    rc, out, _ = _replay(capsys, rec_copy)
    assert rc == 1, out
    assert "1 of " in out and f"first difference: row {row} (tick {row})" in out, out
    diff_lines = out.split("per column")[0].splitlines()[3:]
    assert [line.split()[0] for line in diff_lines] == ["torque2_n_m"], out
    assert repr(original + 1e-9) in out and repr(original) in out
    rc, out, _ = _replay(capsys, rec_copy, "--json")
    doc = json.loads(out)
    assert doc["first_difference"]["row"] == row
    assert list(doc["first_difference"]["columns"]) == ["torque2_n_m"]
    assert doc["columns"]["torque2_n_m"]["max_abs_diff"] == pytest.approx(1e-9, rel=1e-3)
    # within a tolerance it is the same
    rc, out, _ = _replay(capsys, rec_copy, "--tolerance", "1e-6")
    assert rc == 0 and "|diff| <= 1e-06" in out, out


def test_the_tuning_is_applied_from_the_file_that_starts_at_it(rec_copy, capsys):
    """Put the old config in the reload's file: the replay must then differ from that tick."""
    files = _files(rec_copy)
    metas = [schema_metadata(read_schema(f)) for f in files]
    (k,) = [i for i, m in enumerate(metas) if m[rf.META_FILE_REASON] == "tuning"]
    for f, m in zip(files[k:], metas[k:], strict=True):
        table = read_recording(f)
        _rewrite(f, table.replace_schema_metadata({**m, rf.META_RIG: metas[0][rf.META_RIG]}))
    rc, out, _ = _replay(capsys, rec_copy, "--json")
    doc = json.loads(out)
    assert rc == 1 and doc["first_difference"]["row"] == int(metas[k][rf.META_FIRST_ROW]), doc


def test_a_missing_first_file_is_refused(rec_copy, capsys):
    files = _files(rec_copy)
    files[0].unlink()
    rc, out, err = _replay(capsys, rec_copy)
    assert rc == 2 and out == ""
    assert "does not start at the run's start" in err and "(sequence 0) is missing" in err, err
    assert files[1].name in err


def test_a_missing_middle_file_is_refused(rec_copy, capsys):
    files = _files(rec_copy)
    files[2].unlink()
    rc, _, err = _replay(capsys, rec_copy)
    assert rc == 2 and "file(s) 2 of the run are missing" in err, err


def test_dropped_rows_are_refused(rec_copy, capsys):
    """Rows the recorder dropped (a full queue): a gap in the tick numbers."""
    f = _last_with_rows(_files(rec_copy)[1:], 10)  # file 0 is cut short below
    table = read_recording(f)
    first = int(schema_metadata(table.schema)[rf.META_FIRST_ROW])
    _rewrite(f, pa.concat_tables([table.slice(0, 5), table.slice(8)]))
    rc, _, err = _replay(capsys, rec_copy)
    assert rc == 2 and f"ticks {first + 5}..{first + 7} are missing" in err, err
    # a file cut short before the next one: the rows between are missing
    f = _files(rec_copy)[0]
    table = read_recording(f)
    _rewrite(f, table.slice(0, table.num_rows - 3))
    rc, _, err = _replay(capsys, rec_copy)
    n = table.num_rows
    assert rc == 2 and f"rows {n - 3}..{n - 1} are missing (a file cut short?)" in err, err


def test_a_mix_of_runs_is_refused_and_one_can_be_picked(rec_copy, capsys):
    other = rec_copy / "other"
    other.mkdir()
    for f in _files(rec_copy):
        table = read_recording(f)
        meta = schema_metadata(table.schema)
        meta[rf.META_RUN_ID] = "feedc0de00000000"
        _rewrite(other / f.name.replace("ticks-", "ticks-x"), table.replace_schema_metadata(meta))
    rc, _, err = _replay(capsys, rec_copy, other)
    assert rc == 2 and "hold 2 runs" in err and "--run" in err and "feedc0de" in err, err
    rc, out, _ = _replay(capsys, rec_copy, other, "--run", "feedc0de")
    assert rc == 0 and "run feedc0de00000000" in out, out


def test_an_old_recording_is_refused_naming_the_missing_columns(rec_copy, capsys):
    old = rec_copy / "old"
    old.mkdir()
    table = read_recording(_files(rec_copy)[0])
    table = table.select(RECORD_COLUMNS[:31]).replace_schema_metadata(None)
    _rewrite(old / "ticks-20240101-000000-0.arrows", table)
    rc, _, err = _replay(capsys, old)
    assert rc == 2, err
    assert "lacks the columns tick, dt_s, event_flags, swing_t_s" in err and "drive_fault" in err
    rc, _, err = _replay(capsys, rec_copy / "nowhere")
    assert rc == 2 and "no such file or directory" in err


def test_replay_in_small_chunks_finds_the_same(rec_copy, capsys, monkeypatch):
    files = _files(rec_copy)
    _set_value(files[0], "T2_target_n", 3, 1.0)
    _set_value(_last_with_rows(files[1:], 8), "v3_cmd_m_s", 7, 0.5)
    rc, out, _ = _replay(capsys, rec_copy, "--json")
    whole = json.loads(out)
    monkeypatch.setattr(rp, "CHUNK_ROWS", 7)
    rc7, out, _ = _replay(capsys, rec_copy, "--json")
    assert rc == rc7 == 1 and json.loads(out) == whole
    assert whole["ticks_differing"] == 2 and whole["first_difference"]["row"] == 3
    assert whole["columns"]["v3_cmd_m_s"]["ticks_differing"] == 1


def test_a_recording_from_another_controller_version_says_so(rec_copy, capsys):
    for f in _files(rec_copy):
        table = read_recording(f)
        meta = {**schema_metadata(table.schema), rf.META_SOURCE: "0" * 64}
        _rewrite(f, table.replace_schema_metadata(meta))
    rc, out, _ = _replay(capsys, rec_copy)
    assert rc == 0, out  # the same numbers: still identical ...
    assert "controller source 000000000000; this is ppcdm" in out
    assert "a DIFFERENT controller version" in out  # ... but said
    rc, out, _ = _replay(
        capsys, rec_copy, "--set", "controller.tension_loop.integral_per_s=6", "--json"
    )
    doc = json.loads(out)
    assert rc == 1 and doc["version"]["same_source"] is False


def test_a_torn_last_batch_is_replayed_up_to_the_tear_and_said(rec_copy, capsys):
    last = _files(rec_copy)[-1]
    whole = read_recording(last).num_rows
    data = last.read_bytes()
    last.write_bytes(data[: len(data) - 300])  # a crash in the middle of the last write
    table, torn = read_recording_checked(last)
    assert torn and table.num_rows < whole
    rc, out, _ = _replay(capsys, rec_copy)
    assert rc == 0, out  # what is there is identical...
    assert f"warning: {last} ends in a torn batch" in out  # ...and the loss is said
    rc, out, _ = _replay(capsys, rec_copy, "--json")
    assert json.loads(out)["torn"] == [
        f"{last} ends in a torn batch (a crash mid-write): its last ticks are lost"
    ]
