"""The tick record, defined once: every column of a daemon recording, in file order, with its
name, dtype, unit and where its value comes from.

Everything that writes or reads the record derives from :data:`TICK_SCHEMA`: the daemon's row
(:meth:`TickSchema.row_builder`), the recorder's columns and string columns, the replay's
inputs and compared columns (:mod:`ppcdm_ctrl.recording.format`), the offline loop's telemetry
columns and the report's series. Adding a channel is one :class:`Column` here (plus the field
that carries it, e.g. in ``hal.types.SensorSnapshot``).

A column's *source* says what it is to the replay:

* ``TICK``: the tick's inputs (``now``, ``dt``, ``events``, ``tick``) and ``SNAPSHOT`` (the
  ``SensorSnapshot`` the tick read): what rebuilds the tick;
* ``COMMAND`` (the ``DriveCommand`` it produced) and ``CONTROLLER`` (the controller's
  ``TickRecord``, ``Controller.last``): what the replay compares;
* ``LOOP``: the loop's timing of the tick (wake-up latency, compute time): neither.

The row builder is Python source generated from the columns and compiled once (as
``dataclasses`` builds ``__init__``): one tuple of attribute reads, as cheap as a hand-written
one (``benchmarks/bench_record_row.py``), so the hot path pays nothing for the generality.
"""

from __future__ import annotations

import dataclasses
import enum
import keyword
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from hal.types import DriveCommand, SensorSnapshot
from ppcdm_ctrl.control.controller import TickRecord

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

EVENT_START = 1  # controller.start(now) before this tick
EVENT_STOP = 2  # controller.request_stop(now, cause) before this tick
EVENT_TUNING = 4  # controller.apply_tuning(new config) before this tick
EVENT_RESET = 8  # supervisor.reset(now) before this tick (an operator reset of SAFE)
# event_flags as floats, indexed by the bit set: no float made per tick
FLAG_VALUES = tuple(float(i) for i in range(2 * EVENT_RESET))

FLOAT64 = "float64"
STRING = "string"


class Source(enum.Enum):
    """Where a column's value comes from (the row builder's argument that holds it)."""

    TICK = "tick"  # the tick's inputs: now, dt, events, tick (its index)
    SNAPSHOT = "snap"  # hal.types.SensorSnapshot, as the tick read it
    COMMAND = "cmd"  # hal.types.DriveCommand, as the tick produced it
    CONTROLLER = "rec"  # ppcdm_ctrl.control.controller.TickRecord (Controller.last)
    LOOP = "loop"  # the loop's figures of the tick: latency_s, compute_s


TICK_FIELDS = ("now", "dt", "events", "tick")
LOOP_FIELDS = ("latency_s", "compute_s")
# how a value becomes a float64 in the row: as it is, float(x), 1.0/0.0, or the event bit set
ENCODINGS = ("", "float", "int", "bool", "flags")  # int: a snapshot int, decoded back as int


@dataclass(frozen=True)
class Column:
    """One column of the tick record.

    :param name: the column's name in the files.
    :param source: where the value comes from.
    :param field: the attribute of the source object (for ``TICK``/``LOOP``: the row builder's
        argument, one of :data:`TICK_FIELDS` / :data:`LOOP_FIELDS`).
    :param unit: SI unit, or what the number is (``enum``, ``bool``, ``flags``, ``text``).
    :param index: the element of a sequence field (``tension_n[1]``), or None.
    :param encode: how the value becomes a float64 (:data:`ENCODINGS`).
    :param dtype: ``float64`` or ``string``.
    :param series: the report's series the column feeds (``run_model.SERIES``), or "".
    :param series_how: how the report names its origin (default: ``measured`` for the snapshot,
        ``recorded`` otherwise).
    :param offline: kept by the offline closed loop's telemetry (``tools.offline``).
    :param default: for a column added after recordings existed: the value (as recorded: a
        float, or text for a string column) that a recording without it stands for; such a
        column is not required to replay.
    """

    name: str
    source: Source
    field: str
    unit: str
    index: int | None = None
    encode: str = ""
    dtype: str = FLOAT64
    series: str = ""
    series_how: str = ""
    offline: bool = False
    default: float | str | None = None

    @property
    def how(self) -> str:
        """The report's word for where the series came from."""
        if self.series_how:
            return self.series_how
        return "measured" if self.source is Source.SNAPSHOT else "recorded"


class SchemaError(ValueError):
    """A tick schema that cannot be built (names the column and what is allowed)."""


BUILDER_ARGS = ("now", "dt", "snap", "cmd", "rec", "tick", "latency_s", "compute_s", "events")


class TickSchema:
    """An ordered set of :class:`Column` and what derives from it.

    *snapshot_type* is the sensor snapshot class the replay fills (a ``SensorSnapshot`` or a
    subclass with more channels); the snapshot columns are checked against it.
    """

    def __init__(self, columns: Iterable[Column], snapshot_type: type = SensorSnapshot) -> None:
        self.columns: tuple[Column, ...] = tuple(columns)
        self.snapshot_type = snapshot_type
        _check(self.columns, snapshot_type)
        c = self.columns
        self.names: tuple[str, ...] = tuple(x.name for x in c)
        self.string_names = tuple(x.name for x in c if x.dtype == STRING)
        # what rebuilds a tick (its inputs and the snapshot it read), what it produced
        self.input_names = tuple(x.name for x in c if x.source in (Source.TICK, Source.SNAPSHOT))
        self.snapshot_columns = tuple(x for x in c if x.source is Source.SNAPSHOT)
        self.command_names = tuple(x.name for x in c if x.source is Source.COMMAND)
        self.controller_names = tuple(x.name for x in c if x.source is Source.CONTROLLER)
        self.compared_names = tuple(
            x.name for x in c if x.source in (Source.COMMAND, Source.CONTROLLER)
        )
        self.required_names = tuple(
            x.name for x in c if x.source is not Source.LOOP and x.default is None
        )
        self.defaults = {x.name: x.default for x in c if x.default is not None}
        self.offline_names = tuple(x.name for x in c if x.offline)
        self.units = {x.name: x.unit for x in c}

    def __len__(self) -> int:
        return len(self.columns)

    def __repr__(self) -> str:
        return f"TickSchema({len(self.columns)} columns: {', '.join(self.names)})"

    def column(self, name: str) -> Column:
        for x in self.columns:
            if x.name == name:
                return x
        raise KeyError(f"{name!r}: no such column in the tick schema")

    def extended(self, *columns: Column, snapshot_type: type | None = None) -> TickSchema:
        """This schema with *columns* appended (e.g. a new channel in a test)."""
        return TickSchema(self.columns + columns, snapshot_type or self.snapshot_type)

    def series(self) -> dict[str, tuple[tuple[str, str], ...]]:
        """Report series -> the columns that feed it, as (column, how), first present wins."""
        out: dict[str, tuple[tuple[str, str], ...]] = {}
        for x in self.columns:
            if x.series:
                out[x.series] = (*out.get(x.series, ()), (x.name, x.how))
        return out

    def row_builder(self, names: Sequence[str] | None = None) -> Callable[..., tuple]:
        """A function ``(now, dt, snap, cmd, rec, tick, latency_s, compute_s, events) -> tuple``
        of the values of *names* (default: every column, the recorded row), in that order.

        Generated source, compiled once: a single tuple display of attribute reads, what a
        hand-written one costs (plus the call). Its text is the function's ``source`` attribute.
        """
        cols = self.columns if names is None else tuple(self.column(n) for n in names)
        return _compile_builder(cols)

    def snapshot_filler(self) -> Callable[[object, int, Sequence[Sequence]], None]:
        """A function ``fill(snap, i, values)`` setting every snapshot field from row *i* of
        *values*, one sequence per column of :attr:`snapshot_columns` (decoded as recorded:
        ``bool`` from 1.0, a missing string as "")."""
        return _compile_filler(self.snapshot_columns)


# --- checks ---------------------------------------------------------------------------------
def _check(columns: tuple[Column, ...], snapshot_type: type) -> None:
    if not columns:
        raise SchemaError("tick schema: no columns")
    if not (isinstance(snapshot_type, type) and issubclass(snapshot_type, SensorSnapshot)):
        raise SchemaError(f"tick schema: snapshot_type {snapshot_type!r} is no SensorSnapshot")
    seen: set[str] = set()
    samples: dict[Source, DataclassInstance] = {
        Source.SNAPSHOT: snapshot_type(),
        Source.COMMAND: DriveCommand(),
        Source.CONTROLLER: TickRecord(),
    }
    for k, c in enumerate(columns):
        if not isinstance(c, Column):
            raise SchemaError(f"tick schema column {k}: {c!r} is no Column")
        where = f"tick schema column {k} ({c.name!r})"
        if not c.name or not c.name.isprintable() or c.name != c.name.strip():
            raise SchemaError(f"{where}: a name must be non-empty printable text")
        if c.name in seen:
            raise SchemaError(f"{where}: the name is used twice")
        seen.add(c.name)
        if not isinstance(c.source, Source):
            raise SchemaError(f"{where}: source {c.source!r}; allowed: {[s.name for s in Source]}")
        if c.dtype not in (FLOAT64, STRING):
            raise SchemaError(f"{where}: dtype {c.dtype!r}; allowed: {FLOAT64!r}, {STRING!r}")
        if c.encode not in ENCODINGS:
            raise SchemaError(f"{where}: encode {c.encode!r}; allowed: {ENCODINGS}")
        if c.dtype == STRING and (c.encode or c.source is not Source.SNAPSHOT or c.series):
            raise SchemaError(
                f"{where}: a string column is a snapshot field as it is (no encode, no series)"
            )
        if c.encode == "flags" and c.field != "events":
            raise SchemaError(f"{where}: encode 'flags' is for the tick's events only")
        if c.source is Source.SNAPSHOT and c.encode not in ("", "bool", "int"):
            raise SchemaError(
                f"{where}: a snapshot field is recorded as it is, as a bool or as an int (the "
                f"replay decodes it back); encode {c.encode!r} is not allowed"
            )
        if c.index is not None and (not isinstance(c.index, int) or c.index < 0):
            raise SchemaError(f"{where}: index {c.index!r}; allowed: None or an int >= 0")
        if not c.field.isidentifier() or keyword.iskeyword(c.field):
            raise SchemaError(f"{where}: field {c.field!r} is no attribute name")
        if c.source in (Source.TICK, Source.LOOP):
            allowed = TICK_FIELDS if c.source is Source.TICK else LOOP_FIELDS
            if c.field not in allowed or c.index is not None:
                raise SchemaError(
                    f"{where}: {c.source.name} field {c.field!r}; allowed: {allowed}, no index"
                )
            continue
        sample = samples[c.source]
        names = [f.name for f in dataclasses.fields(sample)]
        if c.field not in names:
            raise SchemaError(
                f"{where}: {type(sample).__name__} has no field {c.field!r}; it has: "
                + ", ".join(names)
            )
        value = getattr(sample, c.field)
        if c.index is not None:
            try:
                value[c.index]
            except (TypeError, IndexError):
                raise SchemaError(
                    f"{where}: {type(sample).__name__}.{c.field} has no element {c.index}"
                ) from None
        elif isinstance(value, list | tuple):
            raise SchemaError(
                f"{where}: {type(sample).__name__}.{c.field} is a sequence: give its index"
            )
        if c.dtype == STRING and not isinstance(value, str):
            raise SchemaError(f"{where}: {type(sample).__name__}.{c.field} is no text")


# --- generated code -------------------------------------------------------------------------
def _compile(src: str, name: str, what: str) -> Callable:
    namespace: dict = {"_FLAGS": FLAG_VALUES}
    exec(compile(src, f"<tick schema {what}>", "exec"), namespace)  # our own generated source
    fn = namespace[name]
    fn.source = src
    return fn


def _compile_builder(columns: Sequence[Column]) -> Callable[..., tuple]:
    prelude: dict[str, str] = {}  # sequence fields read once: local name -> expression
    values = []
    for c in columns:
        if c.source in (Source.TICK, Source.LOOP):
            expr = c.field
        elif c.index is None:
            expr = f"{c.source.value}.{c.field}"
        else:
            local = f"{c.source.value}_{c.field}"
            prelude.setdefault(local, f"{c.source.value}.{c.field}")
            expr = f"{local}[{c.index}]"
        if c.encode in ("float", "int"):
            expr = f"float({expr})"
        elif c.encode == "bool":
            expr = f"(1.0 if {expr} else 0.0)"
        elif c.encode == "flags":
            expr = f"_FLAGS[{expr}]"
        values.append(f"        {expr},  # {c.name}")
    lines = [f"def row({', '.join(BUILDER_ARGS)}):"]
    lines += [f"    {local} = {expr}" for local, expr in prelude.items()]
    lines += ["    return (", *values, "    )", ""]
    return _compile("\n".join(lines), "row", "row builder")


def _compile_filler(columns: Sequence[Column]) -> Callable:
    prelude: dict[str, str] = {}
    body = []
    for k, c in enumerate(columns):
        value = f"values[{k}][i]"
        if c.encode == "bool":
            value = f"{value} == 1.0"
        elif c.encode == "int":
            value = f"int({value})"
        elif c.dtype == STRING:
            value = f"{value} or ''"
        if c.index is None:
            body.append(f"    snap.{c.field} = {value}  # {c.name}")
        else:
            local = f"snap_{c.field}"
            prelude.setdefault(local, f"snap.{c.field}")
            body.append(f"    {local}[{c.index}] = {value}  # {c.name}")
    lines = ["def fill(snap, i, values):"]
    lines += [f"    {local} = {expr}" for local, expr in prelude.items()]
    lines += body or ["    pass"]
    lines.append("")
    return _compile("\n".join(lines), "fill", "snapshot filler")


# --- the record -----------------------------------------------------------------------------
T, S, C, R, L = Source.TICK, Source.SNAPSHOT, Source.COMMAND, Source.CONTROLLER, Source.LOOP

# In the order of the files. The first 31 are the original columns (kept for the tools that
# read them); the rest were added for the replay. Never reorder or rename: recordings made
# before a change must replay after it.
# fmt: off
COLUMNS: tuple[Column, ...] = (
    Column("t_s", T, "now", "s", offline=True),
    Column("state", R, "state", "enum", encode="float", series="state", offline=True),
    Column("theta_x_meas_rad", S, "theta_x_rad", "rad", series="theta_x_rad"),
    Column("theta_y_meas_rad", S, "theta_y_rad", "rad", series="theta_y_rad"),
    Column("theta_x_est_rad", R, "theta_x_rad", "rad", series="theta_x_rad",
           series_how="estimated", offline=True),
    Column("theta_y_est_rad", R, "theta_y_rad", "rad", series="theta_y_rad",
           series_how="estimated", offline=True),
    Column("rate_x_est_rad_s", R, "rate_x_rad_s", "rad/s", offline=True),
    Column("rate_y_est_rad_s", R, "rate_y_rad_s", "rad/s", offline=True),
    Column("T1_meas_n", S, "tension_n", "N", 0, series="T1_N"),
    Column("T2_meas_n", S, "tension_n", "N", 1, series="T2_N"),
    Column("T3_meas_n", S, "tension_n", "N", 2, series="T3_N"),
    Column("T_lift_meas_n", S, "lift_tension_n", "N", series="T_lift_N"),
    Column("T1_target_n", R, "target_tension_n", "N", 0, offline=True),
    Column("T2_target_n", R, "target_tension_n", "N", 1, offline=True),
    Column("T3_target_n", R, "target_tension_n", "N", 2, offline=True),
    Column("torque1_n_m", C, "torque_n_m", "N m", 0),
    Column("torque2_n_m", C, "torque_n_m", "N m", 1),
    Column("torque3_n_m", C, "torque_n_m", "N m", 2),
    Column("v1_cmd_m_s", C, "cable_speed_m_s", "m/s", 0, offline=True),
    Column("v2_cmd_m_s", C, "cable_speed_m_s", "m/s", 1, offline=True),
    Column("v3_cmd_m_s", C, "cable_speed_m_s", "m/s", 2, offline=True),
    Column("Fx_demand_n", R, "force_demand_n", "N", 0, offline=True),
    Column("Fy_demand_n", R, "force_demand_n", "N", 1, offline=True),
    Column("gamma", R, "gamma", "1", offline=True),
    Column("roll_rad", S, "roll_rad", "rad", series="roll_rad"),
    Column("pitch_rad", S, "pitch_rad", "rad", series="pitch_rad"),
    Column("hoist_m", S, "hoist_m", "m", series="H_m"),
    Column("slew_rad", S, "slew_rad", "rad", series="slew_rad"),
    Column("luff_rad", S, "luff_rad", "rad", series="luff_rad"),
    Column("latency_s", L, "latency_s", "s", series="latency_s"),
    Column("compute_s", L, "compute_s", "s", series="compute_s", offline=True),
    Column("tick", T, "tick", "count", encode="float"),
    Column("dt_s", T, "dt", "s"),
    Column("event_flags", T, "events", "flags", encode="flags"),
    Column("swing_t_s", S, "swing_t_s", "s"),
    Column("load_t_s", S, "load_t_s", "s"),
    Column("ship_t_s", S, "ship_t_s", "s"),
    Column("crane_t_s", S, "crane_t_s", "s"),
    Column("winch_t_s", S, "winch_t_s", "s"),
    Column("roll_rate_rad_s", S, "roll_rate_rad_s", "rad/s"),
    Column("pitch_rate_rad_s", S, "pitch_rate_rad_s", "rad/s"),
    Column("drum1_rad", S, "drum_angle_rad", "rad", 0),
    Column("drum2_rad", S, "drum_angle_rad", "rad", 1),
    Column("drum3_rad", S, "drum_angle_rad", "rad", 2),
    Column("drives_ok", S, "drives_ok", "bool", encode="bool"),
    Column("enable", C, "enable", "bool", encode="bool"),
    Column("mode", C, "mode", "enum", encode="float"),
    Column("assist_n", R, "assist_n", "N", offline=True),
    Column("drive_fault", S, "drive_fault", "text", dtype=STRING),
    # added with the sensor nodes' own fault reports (EMCY, NMT); older recordings had none
    Column("sensor_fault", S, "sensor_fault", "text", dtype=STRING, default=""),
    Column("sensor_fault_hard", S, "sensor_fault_hard", "bool", encode="bool", default=0.0),
    # added with the degraded mode: the cable index of the one drive lost, -1 none (older: -1)
    Column("lost_drive", S, "lost_drive", "index", encode="int", default=-1.0),
)
# fmt: on
del T, S, C, R, L

TICK_SCHEMA = TickSchema(COLUMNS)
# the daemon's row: (now, dt, snap, cmd, rec, tick, latency_s, compute_s, events) -> tuple
build_row = TICK_SCHEMA.row_builder()
