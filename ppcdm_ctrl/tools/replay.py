"""Replay a daemon recording through the controller and compare, tick by tick.

The controller is pure computation on ``(now, dt, SensorSnapshot)`` plus the operator events
between ticks (start, stop request, tuning reload), so a recording that keeps all of them, and
the config the controller ran with, determines every command it sent. :func:`replay` rebuilds
the :class:`~ppcdm_ctrl.control.controller.Controller` from the recorded config, feeds it each row's
snapshot with the recorded ``now``, ``dt`` and events, and compares what it produces (the drive
command, and the controller's targets, estimates and state) with what was recorded. The same
controller source gives the same bits; anything else gives a diff.

The recording format is :mod:`ppcdm_ctrl.recording.format`; which columns are inputs and which
are compared, and how a row's inputs fill the snapshot, come from its tick schema
(:mod:`ppcdm_ctrl.recording.schema`).

Nothing here reads a clock or a random source: the same recording replays the same way.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ppcdm_ctrl.model.config_loader import ConfigError
from ppcdm_ctrl.recording.format import (
    EVENT_RESET,
    EVENT_START,
    EVENT_STOP,
    EVENT_TUNING,
    META_BASE_Z,
    META_FILE_REASON,
    META_FILE_SEQ,
    META_FIRST_ROW,
    META_RIG,
    META_RUN_ID,
    META_SOURCE,
    META_STARTED,
    REQUIRED_META,
    controller_source_hash,
)
from ppcdm_ctrl.recording.schema import TICK_SCHEMA, TickSchema


class RecordingError(Exception):
    """A recording that cannot be replayed (missing columns, a mix of runs, a gap, ...)."""


# --- reading a run --------------------------------------------------------------------------
@dataclass
class RecordedRun:
    """One run's files in order, with each file's metadata (its rows are read by the replay,
    one file at a time)."""

    run_id: str
    files: list[Path]
    metadata: list[dict[str, str]]  # per file
    first_rows: list[int]  # per file: the run's row it starts at
    skipped: list[str] = field(default_factory=list)  # notes on files left out
    schema: TickSchema = TICK_SCHEMA  # the columns the files hold (checked by load_run)

    @property
    def meta(self) -> dict[str, str]:
        return self.metadata[0]


def _collect(paths: Sequence[str | Path]) -> list[Path]:
    files: list[Path] = []
    for raw in paths:
        p = Path(raw)
        if p.is_dir():
            found = sorted(p.glob("*.arrows"))
            if not found:
                raise RecordingError(f"{p}: no recording files (*.arrows) in this directory")
            files.extend(found)
        elif p.is_file():
            files.append(p)
        else:
            raise RecordingError(f"{p}: no such file or directory")
    seen: set[Path] = set()
    out = []
    for f in files:
        key = f.resolve()
        if key not in seen:
            seen.add(key)
            out.append(f)
    return out


def _describe_runs(groups: Mapping[str | None, list[tuple[Path, dict]]]) -> list[str]:
    lines = []
    for run_id, items in groups.items():
        names = [p.name for p, _ in items]
        shown = ", ".join(names[:3]) + (f", ... ({len(names)} files)" if len(names) > 3 else "")
        if run_id is None:
            lines.append(f"  no run id (recorded before replay was possible): {shown}")
        else:
            started = items[0][1].get(META_STARTED, "?")
            lines.append(f"  run {run_id} (started {started}): {shown}")
    return lines


def load_run(
    paths: Sequence[str | Path], run: str | None = None, schema: TickSchema = TICK_SCHEMA
) -> RecordedRun:
    """The files of one run, checked (from their schemas) and in order.

    *paths* are recording files and/or directories (every ``*.arrows`` in them). *run* picks one
    run out of several: a run id (or a prefix of it) or ``latest``. *schema* is the tick schema
    the files were written with (the replay needs its inputs and compared columns).

    :raises RecordingError: a mix of runs, a file without the columns or metadata replay needs,
        a missing first file or a gap between files. (Rows missing inside the files are found
        by :func:`replay`, which reads them.)
    """
    from ppcdm_ctrl.recording.writer import read_schema, schema_metadata

    skipped: list[str] = []
    groups: dict[str | None, list[tuple[Path, dict]]] = {}
    columns: dict[Path, list[str]] = {}
    for f in _collect(paths):
        arrow_schema = read_schema(f)
        if arrow_schema is None:
            skipped.append(f"{f}: skipped, no schema (a file cut off before its first write)")
            continue
        meta = schema_metadata(arrow_schema)
        columns[f] = arrow_schema.names
        groups.setdefault(meta.get(META_RUN_ID), []).append((f, meta))
    if not groups:
        raise RecordingError("no readable recording files: " + "; ".join(skipped))
    if run is not None:
        ids = [r for r in groups if r is not None]
        if run == "latest":
            chosen = max(ids, key=lambda r: groups[r][0][1].get(META_STARTED, ""), default=None)
        else:
            matches = [r for r in ids if r == run or r.startswith(run)]
            chosen = matches[0] if len(matches) == 1 else None
        if chosen is None:
            raise RecordingError(
                f"--run {run}: no single run matches; the files given hold:\n"
                + "\n".join(_describe_runs(groups))
            )
        groups = {chosen: groups[chosen]}
    if len(groups) > 1:
        raise RecordingError(
            f"the files given hold {len(groups)} runs, replay takes one; pass one run's files "
            "or pick one with --run ID (or --run latest):\n" + "\n".join(_describe_runs(groups))
        )
    ((run_id, items),) = groups.items()
    for f, meta in items:
        have = set(columns[f])
        missing = [c for c in schema.required_names if c not in have]
        if missing:
            raise RecordingError(
                f"{f}: cannot replay this recording: it lacks the columns {', '.join(missing)} "
                "(recorded by a version of ppcdm before replay); record a new run"
            )
        absent = [k for k in REQUIRED_META if k not in meta]
        if absent:
            raise RecordingError(
                f"{f}: cannot replay: its schema metadata lacks {', '.join(absent)}"
            )
    try:
        items.sort(key=lambda item: int(item[1][META_FILE_SEQ]))
        seqs = [int(m[META_FILE_SEQ]) for _, m in items]
        first_rows = [int(m[META_FIRST_ROW]) for _, m in items]
    except ValueError as exc:
        raise RecordingError(f"run {run_id}: unreadable file sequence metadata: {exc}") from None
    if seqs[0] != 0:
        raise RecordingError(
            f"run {run_id}: the recording does not start at the run's start: its first file "
            f"(sequence 0) is missing; the earliest given is {items[0][0]} (sequence {seqs[0]}, "
            f"from row {first_rows[0]})"
        )
    for (fa, _), (fb, _), a, b in zip(items, items[1:], seqs, seqs[1:], strict=False):
        if b == a:
            raise RecordingError(f"run {run_id}: {fa} and {fb} are both file {a} of the run")
        if b != a + 1:
            gap = ", ".join(str(k) for k in range(a + 1, b))
            raise RecordingError(
                f"run {run_id}: file(s) {gap} of the run are missing, between {fa} and {fb}"
            )
    return RecordedRun(
        run_id=str(run_id),
        files=[f for f, _ in items],
        metadata=[m for _, m in items],
        first_rows=first_rows,
        skipped=skipped,
        schema=schema,
    )


# --- config ------------------------------------------------------------------------------------
def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """``["a.b=1", ...]`` -> ``{"a.b": 1}``; each VALUE is read as YAML (700, true, hold)."""
    import yaml

    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key or any(not part for part in key.split(".")):
            raise ConfigError(
                "--set", [f"{item!r}: expected KEY=VALUE, e.g. controller.hold.stiffness_n_m=700"]
            )
        try:
            out[key] = yaml.safe_load(text)
        except yaml.YAMLError:
            out[key] = text
    return out


def rig_from_metadata(meta: Mapping[str, str], overrides: Mapping[str, Any] | None = None):
    """The ``params.Rig`` a file's metadata carries, with *overrides* (dotted keys) applied
    and the whole validated as a rig file is.

    :raises ConfigError: a bad key or value in *overrides* (named ``--set``).
    :raises RecordingError: recorded config that no longer validates.
    """
    import pydantic

    from ppcdm_ctrl.model.config_loader import describe_errors
    from ppcdm_ctrl.model.params import Rig

    try:
        data = json.loads(meta[META_RIG])
    except (KeyError, json.JSONDecodeError) as exc:
        raise RecordingError(f"unreadable recorded config ({META_RIG}): {exc}") from None
    if not overrides:
        try:
            return Rig.model_validate(data)
        except pydantic.ValidationError as exc:
            problems = "; ".join(describe_errors(Rig, exc))
            raise RecordingError(
                f"the recorded config does not validate with this version: {problems}"
            ) from None
    from ppcdm_ctrl.model.overlay import set_paths

    data = set_paths(data, overrides, "--set")
    try:
        return Rig.model_validate(data)
    except pydantic.ValidationError as exc:
        raise ConfigError("--set", describe_errors(Rig, exc)) from None


# --- the replay --------------------------------------------------------------------------------
CHUNK_ROWS = 8192  # rows turned into Python floats at a time (memory stays flat on long runs)


@dataclass
class ColumnDiff:
    """How one compared column differed over the run."""

    ticks: int = 0  # ticks where it differs
    max_abs_diff: float = 0.0  # over those ticks (inf: a NaN on one side only)
    first_row: int | None = None
    max_row: int | None = None


@dataclass
class FirstDifference:
    """The first tick that differs: every compared column's recorded and replayed value."""

    row: int
    tick: int
    t_s: float  # from the run's first tick
    recorded: list[float]
    replayed: list[float]
    differs: list[bool]


@dataclass
class ReplayResult:
    """What :func:`replay` found."""

    run: RecordedRun
    tolerance: float
    overrides: dict[str, Any]
    columns: list[str]
    n_ticks: int
    n_differing: int
    diffs: dict[str, ColumnDiff]
    first: FirstDifference | None
    duration_s: float  # first tick to last
    tunings_applied: int
    transitions: list[tuple[float, str, str, str]]  # replayed: (t from start, from, to, cause)
    torn: list[str] = field(default_factory=list)  # files ending in a torn batch (ticks lost)

    @property
    def identical(self) -> bool:
        return self.n_differing == 0

    @property
    def same_source(self) -> bool:
        return self.run.meta.get(META_SOURCE) == controller_source_hash()


def abs_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a - b|; 0 where both are NaN, inf where only one is."""
    with np.errstate(invalid="ignore"):
        d = np.abs(a - b)
    nan_a, nan_b = np.isnan(a), np.isnan(b)
    d[nan_a & nan_b] = 0.0
    d[np.isnan(d)] = np.inf  # one side NaN, or inf - inf
    return d


def _differs(a: np.ndarray, b: np.ndarray, tolerance: float) -> np.ndarray:
    both_nan = np.isnan(a) & np.isnan(b)
    if tolerance > 0.0:
        with np.errstate(invalid="ignore"):
            same = np.abs(a - b) <= tolerance
        same |= a == b  # equal infinities
    else:  # exact: the same number (0.0 and -0.0 are the same; the drives cannot tell)
        same = a == b
    return ~(same | both_nan)


def replay(
    run: RecordedRun, overrides: Mapping[str, Any] | None = None, tolerance: float = 0.0
) -> ReplayResult:
    """Run the controller over *run*'s recorded sensor stream and compare its output.

    The files are read one at a time and compared in chunks, so a long run needs no more
    memory than its largest file. Each row's snapshot columns fill one snapshot (of the run's
    tick schema's snapshot type); its compared columns are built from the replayed command and
    controller record by the same schema code as the daemon's row.

    :param overrides: dotted config keys set on every recorded config before it is used.
    :param tolerance: absolute tolerance of the comparison; 0: exactly equal (every bit but
        the sign of a zero; NaN equals NaN).
    :raises RecordingError: rows missing (a gap in the tick numbers or between files), or a
        tuning event without its config.
    :raises ConfigError: a bad key or value in *overrides*.
    """
    from ppcdm_ctrl.control.controller import Controller
    from ppcdm_ctrl.control.supervisor import State
    from ppcdm_ctrl.recording.writer import read_recording_checked

    torn: list[str] = []

    overrides = dict(overrides or {})
    rigs = [rig_from_metadata(m, overrides) for m in run.metadata]
    try:
        base_z = float(run.meta[META_BASE_Z])
    except ValueError:
        raise RecordingError(f"unreadable {META_BASE_Z}: {run.meta[META_BASE_Z]!r}") from None
    ctl = Controller(rigs[0], base_z_m=base_z)
    schema = run.schema
    snap = schema.snapshot_type()
    fill = schema.snapshot_filler()
    snapshot_names = [c.name for c in schema.snapshot_columns]
    compared_names = list(schema.compared_names)
    compared = schema.row_builder(compared_names)  # (now, dt, snap, cmd, rec, ...) -> tuple
    nan = math.nan
    ncol = len(compared_names)
    diffs = {c: ColumnDiff() for c in compared_names}
    first: FirstDifference | None = None
    n_differing = 0
    tunings = 0
    row0 = 0  # the run's row of the current chunk's first row
    t0 = t_last = math.nan
    for k, (f, meta) in enumerate(zip(run.files, run.metadata, strict=True)):
        if run.first_rows[k] != row0:
            raise RecordingError(
                f"run {run.run_id}: {f} starts at row {run.first_rows[k]} but the files before "
                f"it end at row {row0}: rows {row0}..{run.first_rows[k] - 1} are missing "
                "(a file cut short?)"
            )
        if (
            k
            and meta.get(META_FILE_REASON) != "tuning"
            and meta[META_RIG] != (run.metadata[k - 1][META_RIG])
        ):
            raise RecordingError(f"{f}: carries a config different from the file before it")
        table, cut = read_recording_checked(f)
        if cut:
            torn.append(f"{f} ends in a torn batch (a crash mid-write): its last ticks are lost")
        if meta.get(META_FILE_REASON) == "tuning" and not (
            table.num_rows and int(table.column("event_flags")[0].as_py()) & EVENT_TUNING
        ):
            raise RecordingError(f"{f}: a tuning file, but its first row is no tuning event")
        for start in range(0, table.num_rows, CHUNK_ROWS):
            chunk = table.slice(start, CHUNK_ROWS)
            m = chunk.num_rows
            tick = chunk.column("tick").to_numpy()
            want = np.arange(row0, row0 + m, dtype=np.float64)
            if not np.array_equal(tick, want):
                j = int(np.flatnonzero(tick != want)[0])
                have = row0 + j
                raise RecordingError(
                    f"run {run.run_id}: ticks {have}..{tick[j] - 1:.0f} are missing at row {have} "
                    f"({f}: rows the recorder dropped, or a first file that is not the run's "
                    "start); cannot replay across them"
                )
            have_cols = set(chunk.column_names)
            col: dict[str, list[Any]] = {  # numbers or text, as the column holds them
                c: chunk.column(c).to_pylist()
                if c in have_cols
                else [schema.defaults[c]] * m  # a column added after this recording
                for c in schema.input_names
            }
            t, dt, ev = col["t_s"], col["dt_s"], [int(e) for e in col["event_flags"]]
            if row0 == 0:
                t0 = t[0]
                if not ev[0] & EVENT_START:
                    raise RecordingError(f"run {run.run_id}: its first row is no start event")
            values = [col[c] for c in snapshot_names]
            out = np.empty((m, ncol))
            for i in range(m):
                now = t[i]
                e = ev[i]
                if e & EVENT_TUNING:
                    if start + i != 0 or meta.get(META_FILE_REASON) != "tuning":
                        raise RecordingError(
                            f"row {row0 + i}: a tuning event, but no file with its config starts"
                        )
                    ctl.apply_tuning(rigs[k].controller)
                    tunings += 1
                if e & EVENT_RESET:
                    ctl.supervisor.reset(now)
                if e & EVENT_START:
                    ctl.start(now)
                if e & EVENT_STOP:
                    ctl.request_stop(now, "stop (as recorded)")
                fill(snap, i, values)
                cmd = ctl.tick(now, dt[i], snap)
                out[i] = compared(now, dt[i], snap, cmd, ctl.last, row0 + i, nan, nan, e)
            recorded = np.column_stack(
                [chunk.column(c).to_numpy().astype(np.float64) for c in compared_names]
            )
            bad = _differs(recorded, out, tolerance)
            bad_rows = np.flatnonzero(bad.any(axis=1))
            if bad_rows.size:
                n_differing += int(bad_rows.size)
                diff = np.where(bad, abs_diff(recorded, out), 0.0)
                for j, c in enumerate(compared_names):
                    bj = bad[:, j]
                    if not bj.any():
                        continue
                    cd = diffs[c]
                    cd.ticks += int(bj.sum())
                    if cd.first_row is None:
                        cd.first_row = row0 + int(np.flatnonzero(bj)[0])
                    i_max = int(np.argmax(diff[:, j]))
                    if cd.max_row is None or diff[i_max, j] > cd.max_abs_diff:
                        cd.max_abs_diff, cd.max_row = float(diff[i_max, j]), row0 + i_max
                if first is None:
                    i = int(bad_rows[0])
                    first = FirstDifference(
                        row=row0 + i,
                        tick=row0 + i,
                        t_s=t[i] - t0,
                        recorded=recorded[i].tolist(),
                        replayed=out[i].tolist(),
                        differs=bad[i].tolist(),
                    )
            t_last = t[-1]
            row0 += m
    if row0 == 0:
        raise RecordingError(f"run {run.run_id}: the recording has no rows")
    transitions = [
        (tr.t_s - t0, State(tr.source).name, State(tr.target).name, tr.cause)
        for tr in ctl.supervisor.transitions
    ]
    return ReplayResult(
        run=run,
        tolerance=tolerance,
        overrides=overrides,
        columns=compared_names,
        n_ticks=row0,
        n_differing=n_differing,
        diffs=diffs,
        first=first,
        duration_s=t_last - t0,
        tunings_applied=tunings,
        transitions=transitions,
        torn=torn,
    )
