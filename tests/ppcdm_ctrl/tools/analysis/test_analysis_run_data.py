"""Loading runs for ``ppcdm report``: sim CSVs with their sidecar, recordings with and without
config metadata, directories of recordings, the derived payload path (eq. 14), cable lengths from
drum angles, the metrics, and clear errors naming the file. Synthetic data only (fast)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from ppcdm_ctrl.model.config_loader import ConfigError
from ppcdm_ctrl.model.params import load_rig
from ppcdm_ctrl.tools.analysis.run_data import RigSource, load_runs

REPO = Path(__file__).resolve().parents[4]
RIG_FILE = REPO / "config" / "rig.yaml"
DEG = math.pi / 180


def _rig() -> RigSource:
    return RigSource(RIG_FILE)


def write_sim_csv(path: Path, n: int = 101, meta: dict | None = None, **cols) -> Path:
    """A CSV shaped like ``ppcdm sim --out`` (degrees), 1 kHz, with the given columns."""
    t = np.arange(n) * 1e-3
    data = {"t_s": t, **cols}
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(data)
        w.writerows(np.column_stack([np.broadcast_to(v, t.shape) for v in data.values()]))
    if meta is not None:
        path.with_suffix(".meta.json").write_text(json.dumps(meta), encoding="utf-8")
    return path


def write_recording(
    path: Path, columns: dict[str, np.ndarray], config: dict | None = None, key: str = "ppcdm.rig"
):
    """An Arrow IPC stream like the daemon's, optionally with the rig config as metadata."""
    md = {key.encode(): json.dumps(config).encode()} if config is not None else None
    schema = pa.schema([(c, pa.float64()) for c in columns], metadata=md)
    batch = pa.record_batch([pa.array(v, pa.float64()) for v in columns.values()], schema=schema)
    with pa.OSFile(str(path), "wb") as sink, pa.ipc.new_stream(sink, schema) as writer:
        writer.write_batch(batch)
    return path


# --- sim CSVs --------------------------------------------------------------------------------


def test_sim_csv_degrees_become_radians_and_meta_labels_it(tmp_path: Path) -> None:
    meta = {"controller": "acat", "weight_n": 100.0, "metrics": {"swing_space_cm2": 12.5}}
    p = write_sim_csv(
        tmp_path / "a.csv", meta=meta, theta_x_deg=np.linspace(0, 10, 101), T_lift_N=99.0
    )
    (run,) = load_runs([p], _rig())
    assert run.kind == "sim"
    assert run.label == "acat (PP-PCDM)"
    assert run.controller == "acat"
    assert run.series["theta_x_rad"][-1] == pytest.approx(10 * DEG)
    assert run.weight_n == 100.0
    assert run.metrics == {"swing_space_cm2": 12.5}  # the sim's own metrics, as written
    assert "a.meta.json" in run.metrics_source
    assert not run.has("theta_y_rad")  # optional: simply absent


def test_sim_csv_without_meta_computes_metrics_and_uses_rig_weight(tmp_path: Path) -> None:
    x = np.concatenate([np.linspace(0, 0.2, 50), np.linspace(0.2, -0.1, 51)])
    y = 0.6 + np.linspace(-0.05, 0.05, 101)
    p = write_sim_csv(
        tmp_path / "plain.csv",
        theta_x_deg=np.linspace(-3, 5, 101),
        x_deck_m=x,
        y_deck_m=y,
        T_lift_N=np.linspace(150, 250, 101),
    )
    (run,) = load_runs([p], _rig())
    assert run.label == "plain"
    m = run.metrics
    assert m["theta_x_range_deg"] == pytest.approx([-3, 5])
    assert m["theta_x_pp_deg"] == pytest.approx(8)
    assert m["swing_space_cm2"] == pytest.approx(math.pi / 4 * 30 * 10)
    weight = load_rig(RIG_FILE).weight_n
    assert run.weight_n == pytest.approx(weight)
    assert m["lift_tension_over_weight_max"] == pytest.approx(250 / weight)
    assert any("weight" in n for n in run.notes)


def test_baseline_named_by_meta_is_added_before_the_run(tmp_path: Path) -> None:
    write_sim_csv(tmp_path / "x-none.csv", meta={"controller": "none"}, theta_x_deg=1.0)
    p = write_sim_csv(
        tmp_path / "x.csv", meta={"controller": "hold", "baseline": "x-none.csv"}, theta_x_deg=0.1
    )
    runs = load_runs([p], _rig())
    assert [r.path.name for r in runs] == ["x-none.csv", "x.csv"]
    assert runs[0].label == "none (without PP-PCDM)"
    assert "automatically" in runs[0].notes[0]
    # Given explicitly as well: not twice, and in the user's order.
    runs = load_runs([p, tmp_path / "x-none.csv"], _rig())
    assert [r.path.name for r in runs] == ["x.csv", "x-none.csv"]


def test_missing_baseline_is_noted(tmp_path: Path) -> None:
    p = write_sim_csv(tmp_path / "x.csv", meta={"controller": "hold", "baseline": "gone.csv"})
    (run,) = load_runs([p], _rig())
    assert any("gone.csv" in n and "missing" in n for n in run.notes)


def test_same_labels_are_told_apart(tmp_path: Path) -> None:
    a = write_sim_csv(tmp_path / "a.csv", meta={"controller": "hold"})
    b = write_sim_csv(tmp_path / "b.csv", meta={"controller": "hold"})
    labels = [r.label for r in load_runs([a, b], _rig())]
    assert len(set(labels)) == 2
    assert "a.csv" in labels[0] and "b.csv" in labels[1]


# --- recordings ------------------------------------------------------------------------------


def _swing(n: int = 400, rate_hz: float = 200.0) -> dict[str, np.ndarray]:
    t = 1000.0 + np.arange(n) / rate_hz  # the daemon's monotonic clock: not from 0
    return {
        "t_s": t,
        "theta_x_meas_rad": 0.2 * np.sin(2 * np.pi * 0.5 * (t - 1000.0)),
        "theta_y_meas_rad": 0.1 * np.cos(2 * np.pi * 0.5 * (t - 1000.0)),
    }


def test_recording_derives_the_payload_path_by_eq14(tmp_path: Path) -> None:
    cols = _swing()
    cols["hoist_m"] = np.full(400, 1.5)
    cols["slew_rad"] = np.zeros(400)
    cols["luff_rad"] = np.full(400, 60 * DEG)
    p = write_recording(tmp_path / "ticks-a.arrows", cols)
    (run,) = load_runs([p], _rig())
    assert run.kind == "recording"
    assert run.t_s[0] == 0.0 and run.t_s[-1] == pytest.approx(399 / 200)
    tx, ty = cols["theta_x_meas_rad"], cols["theta_y_meas_rad"]
    # u_S = [sin tx, cos tx sin ty, -cos tx cos ty]; E = (0, L_FE cos(beta), .) for slew 0
    e_y = 1.2 * math.cos(60 * DEG)
    np.testing.assert_allclose(run.series["x_deck_m"], 1.5 * np.sin(tx), atol=1e-12)
    np.testing.assert_allclose(run.series["y_deck_m"], e_y + 1.5 * np.cos(tx) * np.sin(ty))
    assert "eq. 14" in run.sources["x_deck_m"]
    dx = 100 * np.ptp(run.series["x_deck_m"])
    dy = 100 * np.ptp(run.series["y_deck_m"])
    assert run.metrics["swing_space_cm2"] == pytest.approx(math.pi / 4 * dx * dy)
    # Cable I runs from the arm tip N1 = E + (0, L_I, 0) (arm I level) to the payload.
    n1 = np.array([0.0, e_y + 0.4, 0.42 + 1.2 * math.sin(60 * DEG)])
    s = np.stack([run.series["x_deck_m"], run.series["y_deck_m"]], axis=1)
    s_z = n1[2] - 1.5 * np.cos(tx) * np.cos(ty)
    expect = np.sqrt(((s - n1[:2]) ** 2).sum(axis=1) + (s_z - n1[2]) ** 2)
    np.testing.assert_allclose(run.series["L1_m"], expect, rtol=1e-9)


def test_recording_without_hoist_uses_config_and_says_so(tmp_path: Path) -> None:
    p = write_recording(tmp_path / "r.arrows", _swing())
    (run,) = load_runs([p], _rig())
    h = load_rig(RIG_FILE).payload.hoist_length_m
    tx = _swing()["theta_x_meas_rad"]
    np.testing.assert_allclose(run.series["x_deck_m"], h * np.sin(tx), atol=1e-12)
    assert any("hoist length H not recorded" in n for n in run.notes)
    assert any("the recording holds no config" in n for n in run.notes)
    assert not run.has("T1_N")


def test_drum_angles_give_paid_out_length_with_the_recorded_drum_radius(tmp_path: Path) -> None:
    cols = _swing()
    phi = np.linspace(0.0, 4.0, 400)
    cols.update(drum1_rad=3.0 + phi, drum2_rad=np.zeros(400), drum3_rad=-phi)
    config = load_rig(RIG_FILE).model_dump(mode="json")
    config["winch"]["drum_radius_m"] = 0.05  # not the --rig file's 0.025
    config["payload"]["mass_kg"] = 10.0
    p = write_recording(tmp_path / "r.arrows", cols, config)
    (run,) = load_runs([p], _rig())
    L1 = run.series["L1_m"]
    np.testing.assert_allclose(L1 - L1[0], 0.05 * phi, atol=1e-12)
    np.testing.assert_allclose(run.series["L3_m"] - run.series["L3_m"][0], -0.05 * phi)
    # anchored on the geometric length at the start: theta = (0, 0.1 rad), H = 1 m, arm I 0.4 m
    assert L1[0] == pytest.approx(math.hypot(0.4 - math.sin(0.1), math.cos(0.1)))
    np.testing.assert_allclose(run.series["L1_rate_m_s"], 0.05 * 4.0 / (399 / 200), rtol=1e-6)
    assert run.weight_n == pytest.approx(10.0 * 9.81)
    assert run.weight_source == "the recording's config"
    assert "r = 0.05 m" in run.sources["L1_m"]


@pytest.mark.parametrize("key", ["ppcdm.rig", "ppcdm.config"])
def test_config_metadata_under_either_key(tmp_path: Path, key: str) -> None:
    config = load_rig(RIG_FILE).model_dump(mode="json")
    config["payload"]["mass_kg"] = 5.0
    config["controller"]["law"] = "acat"
    p = write_recording(tmp_path / "r.arrows", _swing(), config, key)
    (run,) = load_runs([p], _rig())
    assert run.weight_n == pytest.approx(5.0 * 9.81)
    assert run.label == "r (acat)"  # the law the recording ran, not --rig's


def test_bad_config_metadata_falls_back_to_rig_and_says_so(tmp_path: Path) -> None:
    p = write_recording(tmp_path / "r.arrows", _swing(), {"payload": {"mass_kg": -3}})
    (run,) = load_runs([p], _rig())
    assert run.weight_n == pytest.approx(load_rig(RIG_FILE).weight_n)
    assert run.label == "r"
    assert any("not usable" in n and "mass_kg" in n for n in run.notes)


def test_drum_speed_from_the_winch_samples_not_the_held_ticks(tmp_path: Path) -> None:
    """The winch is sampled at 50 Hz, the ticks at 200 Hz; before its first sample the drum
    angle reads 0 with no sample time."""
    cols = _swing()
    t = cols["t_s"]
    sample_t = t[0] + np.floor((t - t[0]) * 50.0) / 50.0
    drum = 40.0 + 2.0 * (sample_t - t[0])  # 2 rad/s at r = 0.025 m: 0.05 m/s
    sample_t[:3], drum[:3] = np.nan, 0.0
    cols.update(winch_t_s=sample_t, drum1_rad=drum, drum2_rad=drum.copy(), drum3_rad=drum.copy())
    (run,) = load_runs([write_recording(tmp_path / "r.arrows", cols)], _rig())
    rate = run.series["L1_rate_m_s"]
    assert np.isnan(rate[:3]).all()
    np.testing.assert_allclose(rate[3:], 0.05, rtol=1e-9)
    L1 = run.series["L1_m"]
    assert np.isnan(L1[:3]).all()
    assert np.nanmax(L1) - np.nanmin(L1) == pytest.approx(0.025 * 2.0 * (396 / 200), rel=0.02)


def test_recording_metrics_and_supervisor_states(tmp_path: Path) -> None:
    cols = _swing()
    state = np.zeros(400)
    state[100:300] = 2.0  # ACTIVE
    state[300:] = 4.0  # STOPPING
    t1 = np.concatenate([np.full(200, 15.0), np.full(200, 40.0)])
    cols.update(
        state=state,
        T1_meas_n=t1,
        T2_meas_n=np.full(400, 12.0),
        T3_meas_n=np.full(400, 8.0),
        T_lift_meas_n=np.full(400, 150.0),
        latency_s=np.full(400, 0.001),
    )
    p = write_recording(tmp_path / "r.arrows", cols)
    (run,) = load_runs([p], _rig())
    m = run.metrics
    tx_deg = cols["theta_x_meas_rad"] / DEG
    assert m["theta_x_pp_deg"] == pytest.approx(np.ptp(tx_deg))
    assert m["theta_x_rms_deg"] == pytest.approx(np.sqrt(np.mean(tx_deg**2)))
    assert m["supervisor_states"] == ["IDLE", "ACTIVE", "STOPPING"]
    assert m["time_active_s"] == pytest.approx(1.0)
    assert m["cable_tension_min_n"] == 8.0
    assert m["cable_tension_max_n"] == 40.0
    assert m["lift_tension_over_weight_max"] == pytest.approx(150.0 / load_rig(RIG_FILE).weight_n)
    assert m["latency_max_ms"] == pytest.approx(1.0)
    # the same figures over the ACTIVE ticks only
    assert m["active_theta_x_pp_deg"] == pytest.approx(np.ptp(tx_deg[100:300]))
    assert m["active_cable_tension_min_n"] == 8.0
    assert m["active_cable_tension_max_n"] == 40.0
    x = run.series["x_deck_m"][100:300] * 100
    y = run.series["y_deck_m"][100:300] * 100
    assert m["active_swing_space_cm2"] == pytest.approx(math.pi / 4 * np.ptp(x) * np.ptp(y))
    assert m["active_swing_space_cm2"] < m["swing_space_cm2"]
    assert run.sources["T1_N"] == "measured (T1_meas_n)"


def test_directory_is_read_in_name_order_and_gaps_shortened(tmp_path: Path) -> None:
    a, b = _swing(200), _swing(200)
    b["t_s"] = b["t_s"] + 500.0  # the daemon was stopped for ~8 minutes
    b["extra_col"] = np.ones(200)  # a newer file with a column the older lacks
    write_recording(tmp_path / "ticks-2.arrows", b)
    write_recording(tmp_path / "ticks-1.arrows", a)
    write_recording(tmp_path / "ticks-3.arrows", {"t_s": np.empty(0)})  # empty: skipped
    (run,) = load_runs([tmp_path], _rig())
    assert run.label == tmp_path.name
    assert run.details["files"] == "ticks-1.arrows, ticks-2.arrows"
    assert len(run.t_s) == 400
    assert np.all(np.diff(run.t_s) > 0)
    assert run.t_s[200] - run.t_s[199] == pytest.approx(1.0)
    assert any("shortened" in n for n in run.notes)
    assert any("ticks-3.arrows" in n and "skipped" in n for n in run.notes)


# --- bad input --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "content", "words"),
    [
        ("missing.csv", None, "no such file"),
        ("run.txt", "hello", "unknown kind of run"),
        ("no_time.csv", "a,b\n1,2\n", "no t_s column"),
        ("header_only.csv", "t_s,theta_x_deg\n", "no rows"),
        ("junk.arrows", "not arrow at all", "holds no ticks"),
    ],
)
def test_bad_input_names_the_file(tmp_path: Path, name: str, content, words: str) -> None:
    p = tmp_path / name
    if content is not None:
        p.write_text(content, encoding="utf-8")
    with pytest.raises(ConfigError) as exc:
        load_runs([p], _rig())
    assert str(p) in str(exc.value)
    assert words in str(exc.value)


def test_recording_without_time_and_empty_directory(tmp_path: Path) -> None:
    p = write_recording(tmp_path / "r.arrows", {"theta_x_meas_rad": np.zeros(3)})
    with pytest.raises(ConfigError, match="no t_s column"):
        load_runs([p], _rig())
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ConfigError, match=r"holds no \.arrows"):
        load_runs([empty], _rig())


def test_bad_meta_json_is_an_error(tmp_path: Path) -> None:
    p = write_sim_csv(tmp_path / "x.csv")
    p.with_suffix(".meta.json").write_text("{not json", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"x\.meta\.json"):
        load_runs([p], _rig())


def test_a_directory_of_several_daemon_runs_gives_one_run_each(tmp_path: Path) -> None:
    """Runs are told apart by their ppcdm.run_id, files of one run joined by file_seq."""

    def write(name: str, run_id: str, seq: int, t0: float) -> None:
        cols = _swing(100)
        cols["t_s"] = cols["t_s"] + t0
        table = pa.table({k: pa.array(v) for k, v in cols.items()})
        meta = {"ppcdm.run_id": run_id, "ppcdm.file_seq": str(seq)}
        table = table.replace_schema_metadata(meta)
        with (
            pa.OSFile(str(tmp_path / name), "wb") as sink,
            pa.ipc.new_stream(sink, table.schema) as w,
        ):
            w.write_table(table)

    write("ticks-a-1.arrows", "aaaa", 1, 0.5)  # name order is not file order
    write("ticks-a-0.arrows", "aaaa", 0, 0.0)
    write("ticks-b-0.arrows", "bbbb", 0, 900.0)
    runs = load_runs([tmp_path], _rig())
    assert [r.label for r in runs] == ["ticks-a-0", "ticks-b-0"]
    assert runs[0].details["files"] == "ticks-a-0.arrows, ticks-a-1.arrows"
    assert len(runs[0].t_s) == 200 and len(runs[1].t_s) == 100
    assert not any("shortened" in n for r in runs for n in r.notes)


def test_a_torn_last_batch_is_said_on_the_page(tmp_path: Path) -> None:
    cols = _swing(400)
    schema = pa.schema([(c, pa.float64()) for c in cols])
    p = tmp_path / "r.arrows"
    with pa.OSFile(str(p), "wb") as sink, pa.ipc.new_stream(sink, schema) as writer:
        for rows in (slice(0, 200), slice(200, 400)):  # two flushes, the second torn below
            writer.write_batch(pa.record_batch([pa.array(v[rows]) for v in cols.values()], schema))
    p.write_bytes(p.read_bytes()[:-200])
    (run,) = load_runs([p], _rig())
    assert len(run.t_s) == 200
    assert any("r.arrows ends in a torn batch" in n for n in run.notes)
