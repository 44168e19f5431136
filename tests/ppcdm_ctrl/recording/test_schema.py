"""The tick schema: one definition of the recorded columns. It keeps the names and order of the
recordings made before it; its row builder reads each column from its source and its snapshot
filler puts a row back into a snapshot; bad columns are refused naming the column; and adding a
channel is one entry: it reaches the file the recorder writes, the snapshot the replayed
controller sees, and the report's run loader."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from hal.types import DriveCommand, DriveMode, SensorSnapshot
from ppcdm_ctrl.control.controller import Controller, TickRecord
from ppcdm_ctrl.model.params import Rig
from ppcdm_ctrl.recording import format as rf
from ppcdm_ctrl.recording.schema import (
    COLUMNS,
    EVENT_START,
    EVENT_TUNING,
    TICK_SCHEMA,
    Column,
    SchemaError,
    Source,
    TickSchema,
    build_row,
)
from ppcdm_ctrl.recording.writer import Recorder, read_recording, read_schema, schema_metadata
from ppcdm_ctrl.runtime.daemon import RECORD_COLUMNS, RECORD_STRING_COLUMNS

REPO = Path(__file__).resolve().parents[3]

# The recordings' columns as the daemon wrote them before the schema (format 2): a recording
# made then must replay now, so these names and this order are the contract.
FORMAT_2_COLUMNS = (
    "t_s state theta_x_meas_rad theta_y_meas_rad theta_x_est_rad theta_y_est_rad "
    "rate_x_est_rad_s rate_y_est_rad_s T1_meas_n T2_meas_n T3_meas_n T_lift_meas_n "
    "T1_target_n T2_target_n T3_target_n torque1_n_m torque2_n_m torque3_n_m "
    "v1_cmd_m_s v2_cmd_m_s v3_cmd_m_s Fx_demand_n Fy_demand_n gamma roll_rad pitch_rad "
    "hoist_m slew_rad luff_rad latency_s compute_s "
    "tick dt_s event_flags swing_t_s load_t_s ship_t_s crane_t_s winch_t_s "
    "roll_rate_rad_s pitch_rate_rad_s drum1_rad drum2_rad drum3_rad drives_ok "
    "enable mode assist_n drive_fault"
).split()


def test_the_schema_keeps_the_columns_of_earlier_recordings_in_their_order():
    # format 2's columns first, in their order; columns added since only after them, each
    # with the default a recording without it stands for (so older recordings still replay)
    assert list(TICK_SCHEMA.names[: len(FORMAT_2_COLUMNS)]) == FORMAT_2_COLUMNS
    assert list(TICK_SCHEMA.names) == RECORD_COLUMNS
    added = list(TICK_SCHEMA.names[len(FORMAT_2_COLUMNS) :])
    assert added == ["sensor_fault", "sensor_fault_hard", "lost_drive"]
    assert set(TICK_SCHEMA.defaults) == set(added)
    assert RECORD_STRING_COLUMNS == ("drive_fault", "sensor_fault")
    # the replay's column sets, as they were
    assert set(rf.INPUT_COLUMNS) == set(
        "t_s tick dt_s event_flags swing_t_s theta_x_meas_rad theta_y_meas_rad load_t_s "
        "T1_meas_n T2_meas_n T3_meas_n T_lift_meas_n ship_t_s roll_rad pitch_rad "
        "roll_rate_rad_s pitch_rate_rad_s crane_t_s hoist_m slew_rad luff_rad winch_t_s "
        "drum1_rad drum2_rad drum3_rad drives_ok drive_fault sensor_fault sensor_fault_hard "
        "lost_drive".split()
    )
    assert set(rf.COMPARED_COLUMNS) == set(
        "enable mode torque1_n_m torque2_n_m torque3_n_m v1_cmd_m_s v2_cmd_m_s v3_cmd_m_s "
        "state theta_x_est_rad theta_y_est_rad rate_x_est_rad_s rate_y_est_rad_s "
        "T1_target_n T2_target_n T3_target_n Fx_demand_n Fy_demand_n gamma assist_n".split()
    )
    assert set(rf.REQUIRED_COLUMNS) == set(FORMAT_2_COLUMNS) - {"latency_s", "compute_s"}
    assert all(TICK_SCHEMA.units[c] for c in FORMAT_2_COLUMNS)


def test_every_snapshot_field_is_recorded():
    """A channel added to the snapshot but not to the schema would not be replayed."""
    recorded = {(c.field, c.index) for c in TICK_SCHEMA.snapshot_columns}
    snap = SensorSnapshot()
    for f in dataclasses.fields(SensorSnapshot):
        value = getattr(snap, f.name)
        want = (
            {(f.name, i) for i in range(len(value))}
            if isinstance(value, list)
            else {(f.name, None)}
        )
        assert want <= recorded, f"SensorSnapshot.{f.name} is not in the tick schema"


def _filled() -> tuple[SensorSnapshot, DriveCommand, TickRecord]:
    """A snapshot, command and record whose every value is distinct."""
    snap = SensorSnapshot(
        swing_t_s=1.5,
        theta_x_rad=0.01,
        theta_y_rad=-0.02,
        load_t_s=1.25,
        tension_n=[11.0, 12.0, 13.0],
        lift_tension_n=140.0,
        ship_t_s=1.125,
        roll_rad=0.03,
        pitch_rad=-0.04,
        roll_rate_rad_s=0.05,
        pitch_rate_rad_s=-0.06,
        crane_t_s=1.0625,
        hoist_m=2.5,
        slew_rad=0.7,
        luff_rad=1.1,
        winch_t_s=1.03125,
        drum_angle_rad=[0.1, 0.2, math.nan],
        drives_ok=True,
        drive_fault="node 3: under-voltage",
    )
    cmd = DriveCommand(
        enable=True,
        mode=DriveMode.TORQUE,
        cable_speed_m_s=[0.01, 0.02, 0.03],
        torque_n_m=[1.5, 2.5, 3.5],
    )
    rec = TickRecord(
        state=3,
        theta_x_rad=0.011,
        theta_y_rad=-0.021,
        rate_x_rad_s=0.1,
        rate_y_rad_s=-0.2,
        force_demand_n=(4.0, -5.0),
        gamma=0.75,
        target_tension_n=(21.0, 22.0, 23.0),
        assist_n=6.0,
    )
    return snap, cmd, rec


def test_the_row_builder_reads_each_column_from_its_source():
    snap, cmd, rec = _filled()
    row = build_row(2.0, 0.005, snap, cmd, rec, 7, 1e-4, 2e-4, EVENT_START | EVENT_TUNING)
    assert type(row) is tuple and len(row) == len(TICK_SCHEMA.names)
    value = dict(zip(TICK_SCHEMA.names, row, strict=True))
    assert value["t_s"] == 2.0 and value["dt_s"] == 0.005 and value["tick"] == 7.0
    assert value["event_flags"] == 5.0 and value["state"] == 3.0
    assert (value["latency_s"], value["compute_s"]) == (1e-4, 2e-4)
    assert [value[f"T{i}_meas_n"] for i in (1, 2, 3)] == [11.0, 12.0, 13.0]
    assert [value[f"T{i}_target_n"] for i in (1, 2, 3)] == [21.0, 22.0, 23.0]
    assert [value[f"torque{i}_n_m"] for i in (1, 2, 3)] == [1.5, 2.5, 3.5]
    assert [value[f"v{i}_cmd_m_s"] for i in (1, 2, 3)] == [0.01, 0.02, 0.03]
    assert (value["Fx_demand_n"], value["Fy_demand_n"]) == (4.0, -5.0)
    assert (value["theta_x_meas_rad"], value["theta_x_est_rad"]) == (0.01, 0.011)
    assert value["hoist_m"] == 2.5 and value["winch_t_s"] == 1.03125
    assert value["drives_ok"] == value["enable"] == 1.0 and value["mode"] == 10.0
    assert value["drive_fault"] == "node 3: under-voltage" and value["assist_n"] == 6.0
    assert value["sensor_fault"] == "" and value["sensor_fault_hard"] == 0.0
    assert value["lost_drive"] == -1.0
    assert all(type(v) is float for k, v in value.items() if "fault" not in k or "hard" in k), value
    # a subset, in the order asked
    part = TICK_SCHEMA.row_builder(["mode", "t_s"])(2.0, 0.0, snap, cmd, rec, 0, 0.0, 0.0, 0)
    assert part == (10.0, 2.0)
    # the replay's decoding puts the recorded row back into a snapshot, field for field
    back = SensorSnapshot()
    names = [c.name for c in TICK_SCHEMA.snapshot_columns]
    TICK_SCHEMA.snapshot_filler()(back, 0, [[value[n]] for n in names])
    assert math.isnan(back.drum_angle_rad[2])
    back.drum_angle_rad[2] = snap.drum_angle_rad[2] = 0.0  # NaN != NaN
    assert back == snap


@pytest.mark.parametrize(
    ("column", "message"),
    [
        (Column("t_s", Source.TICK, "now", "s"), "'t_s'): the name is used twice"),
        (Column("x", Source.SNAPSHOT, "wind_m_s", "m/s"), "SensorSnapshot has no field 'wind_m_s'"),
        (Column("x", Source.SNAPSHOT, "tension_n", "N"), "tension_n is a sequence: give its index"),
        (Column("x", Source.COMMAND, "torque_n_m", "N m", 3), "torque_n_m has no element 3"),
        (Column("x", Source.CONTROLLER, "gamma", "1", dtype="int32"), "dtype 'int32'"),
        (Column("x", Source.TICK, "wall", "s"), "TICK field 'wall'; allowed: ('now', 'dt'"),
        (Column("x", Source.SNAPSHOT, "hoist_m", "m", encode="float"), "encode 'float' is not"),
        (Column("x", Source.SNAPSHOT, "hoist_m", "m", encode="round"), "encode 'round'"),
        (Column("x", Source.COMMAND, "mode", "enum", dtype="string"), "a string column is"),
        (Column("", Source.SNAPSHOT, "hoist_m", "m"), "a name must be non-empty"),
    ],
)
def test_a_bad_column_is_refused_naming_it(column, message):
    with pytest.raises(SchemaError) as exc:
        TICK_SCHEMA.extended(column)
    assert message in str(exc.value) and f"column {len(COLUMNS)} " in str(exc.value), exc.value


# --- adding a channel is one edit ------------------------------------------------------------
@dataclass(slots=True)
class _WindSnapshot(SensorSnapshot):
    """A HAL that reads one more sensor channel."""

    wind_speed_m_s: float = math.nan


WIND = Column("wind_speed_m_s", Source.SNAPSHOT, "wind_speed_m_s", "m/s", series="wind_m_s")


@pytest.fixture
def wind_schema() -> TickSchema:
    """The project's schema plus the one entry a new channel needs."""
    return TICK_SCHEMA.extended(WIND, snapshot_type=_WindSnapshot)


def _record_run(directory: Path, schema: TickSchema, n: int) -> tuple[Rig, list[float]]:
    """Ticks of a controller on a synthetic sensor stream, recorded as the daemon does: one
    row per tick from the schema's row builder, through the recorder."""
    rig = Rig()
    ctl = Controller(rig)
    snap = schema.snapshot_type()
    build = schema.row_builder()
    rec = Recorder(
        directory,
        schema.names,
        string_columns=schema.string_names,
        metadata=rf.recording_metadata(rig, 0.0, schema=schema),
    ).start()
    wind = []
    for k in range(n):
        now = 100.0 + 0.005 * k
        if k == 0:
            ctl.start(now)
        snap.swing_t_s, snap.theta_x_rad, snap.theta_y_rad = now, 0.01 * math.sin(now), 0.002
        snap.load_t_s, snap.lift_tension_n = now, 0.95 * rig.weight_n
        snap.tension_n[:] = [15.0 + 0.1 * (k % 5), 15.2, 14.9]
        snap.ship_t_s, snap.roll_rad, snap.pitch_rad = now, 0.02, 0.01
        snap.roll_rate_rad_s, snap.pitch_rate_rad_s = 0.001, -0.001
        snap.crane_t_s, snap.hoist_m, snap.slew_rad, snap.luff_rad = now, 1.0, 0.0, 1.0
        snap.winch_t_s, snap.drives_ok = now, True
        snap.drum_angle_rad[:] = [0.01 * k, -0.01 * k, 0.005 * k]
        snap.wind_speed_m_s = 8.0 + 0.25 * (k % 9)
        wind.append(snap.wind_speed_m_s)
        cmd = ctl.tick(now, 0.005, snap)
        events = EVENT_START if k == 0 else 0
        rec.put(build(now, 0.005, snap, cmd, ctl.last, k, 1e-5, 2e-4, events))
    rec.close()
    assert rec.error is None and rec.written == n
    return rig, wind


def test_a_channel_added_to_the_schema_is_recorded_replayed_and_reported(
    wind_schema, tmp_path, monkeypatch
):
    from ppcdm_ctrl.tools import replay as rp
    from ppcdm_ctrl.tools.analysis import run_data

    n = 300
    _, wind = _record_run(tmp_path, wind_schema, n)
    # the recorder's file: the new column after the others, with its unit
    (f,) = sorted(tmp_path.glob("*.arrows"))
    table = read_recording(f)
    assert table.column_names == [*TICK_SCHEMA.names, "wind_speed_m_s"]
    assert table.column("wind_speed_m_s").to_pylist() == wind
    assert '"wind_speed_m_s":"m/s"' in schema_metadata(read_schema(f))[rf.META_UNITS]

    # the replay: the recorded value is in the snapshot the replayed controller sees
    seen = []
    tick = Controller.tick

    def spy(self, now_s, dt_s, snap):
        seen.append(snap.wind_speed_m_s)
        return tick(self, now_s, dt_s, snap)

    monkeypatch.setattr(Controller, "tick", spy)
    result = rp.replay(rp.load_run([tmp_path], schema=wind_schema))
    assert result.identical and result.n_ticks == n
    assert seen == wind
    monkeypatch.setattr(Controller, "tick", tick)
    # ... and the project's own schema still replays the file (the extra column unused)
    assert rp.replay(rp.load_run([tmp_path])).identical

    # the report's run loader reads it as the series the column names
    rig_file = run_data.RigSource(REPO / "config" / "rig.yaml")
    run = run_data.load_recording(tmp_path, rig_file, schema=wind_schema)
    np.testing.assert_array_equal(run.series["wind_m_s"], wind)
    assert run.sources["wind_m_s"] == "measured (wind_speed_m_s)"
    assert set(run_data.RECORDING_COLUMNS) < set(run.series)  # the others, as before
    assert "wind_m_s" not in run_data.load_recording(tmp_path, rig_file).series
