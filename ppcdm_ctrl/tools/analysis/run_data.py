"""Load one run into one in-memory form: a ``ppcdm sim`` CSV or a daemon recording.

A run is a ``run_model.RunData``: time from the run's first sample and named series in SI units
and radians (``theta_x_rad``, ``x_deck_m``, ``L1_m``, ``T_lift_N`` ...; see ``run_model.SERIES``),
each with a line saying where it came from. Every series is optional except time: figures and
metrics use what a run holds and say what it lacks.

* A sim CSV (``ppcdm sim --out X.csv``, degrees at that edge) holds the plant's truth; its
  sidecar ``X.meta.json`` gives the controller, scenario, payload weight and metrics, and may
  name the baseline run without PP-PCDM (``X-none.csv``), which :func:`load_runs` then adds.
* A recording (``ticks-*.arrows``, one file or a directory of them read in name order) holds
  what the controller saw at its own rate: measured angles and tensions, commanded cable speeds,
  ship motion, crane joints. The payload's deck-plane position and the cable lengths are derived
  from the measured angles with eq. 14 and the crane geometry (docs/model.md); with drum angles
  recorded, a cable's paid-out length changes by drum radius x drum angle. Rig values come from
  the recording's ``ppcdm.rig`` (or ``ppcdm.config``) metadata when it has one, else ``--rig``.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ppcdm_ctrl.model.config_loader import ConfigError
from ppcdm_ctrl.recording.format import (
    META_FILE_REASON,
    META_FILE_SEQ,
    META_FIRST_ROW,
    META_RIG,
    META_RUN_ID,
    META_UNITS,
)
from ppcdm_ctrl.recording.schema import TICK_SCHEMA, TickSchema
from ppcdm_ctrl.tools.analysis.run_metrics import compute_metrics
from ppcdm_ctrl.tools.analysis.run_model import CABLES, DEG, RunData

if TYPE_CHECKING:
    from ppcdm_ctrl.model.geometry import ArmGeometry

# schema metadata holding the rig config as JSON (the daemon writes ppcdm.rig)
CONFIG_KEYS = (META_RIG, "ppcdm.config")
# per-file keys of ppcdm_ctrl.recording.writer (and the column units), not shown for the run
PER_FILE_KEYS = (META_FILE_SEQ, META_FIRST_ROW, META_FILE_REASON, META_UNITS)
FROM_RECORDING = "the recording's config"
MAX_FILE_GAP_S = 1.0  # longer gaps between the files of a directory are shortened

# sim CSV column -> (series, scale to SI)
SIM_COLUMNS: dict[str, tuple[str, float]] = {
    "theta_x_deg": ("theta_x_rad", DEG),
    "theta_y_deg": ("theta_y_rad", DEG),
    "x_deck_m": ("x_deck_m", 1.0),
    "y_deck_m": ("y_deck_m", 1.0),
    **{f"L{i}_m": (f"L{i}_m", 1.0) for i in CABLES},
    **{f"L{i}_rate_m_s": (f"L{i}_rate_m_s", 1.0) for i in CABLES},
    **{f"T{i}_N": (f"T{i}_N", 1.0) for i in CABLES},
    "T_lift_N": ("T_lift_N", 1.0),
    "roll_deg": ("roll_rad", DEG),
    "pitch_deg": ("pitch_rad", DEG),
    "H_m": ("H_m", 1.0),
    "slew_deg": ("slew_rad", DEG),
    "luff_deg": ("luff_rad", DEG),
}

# series -> recording columns, as (column, how), first one present wins: the tick schema's
# columns that name a series (ppcdm_ctrl.recording.schema)
RECORDING_COLUMNS: dict[str, tuple[tuple[str, str], ...]] = TICK_SCHEMA.series()


@dataclass(frozen=True)
class RigFacts:
    """The rig values a recording needs for derived series, and where they came from."""

    geometry: ArmGeometry
    slew_rad: float
    luff_rad: float
    hoist_m: float
    drum_radius_m: float
    weight_n: float
    law: str | None
    source: str

    @classmethod
    def from_rig(cls, rig, source: str) -> RigFacts:
        from ppcdm_ctrl.model.geometry import ArmGeometry

        return cls(
            geometry=ArmGeometry.from_params(rig.crane),
            slew_rad=rig.crane.slew_rad,
            luff_rad=rig.crane.luff_rad,
            hoist_m=rig.payload.hoist_length_m,
            drum_radius_m=rig.winch.drum_radius_m,
            weight_n=rig.weight_n,
            law=rig.controller.law,
            source=source,
        )


class RigSource:
    """The ``--rig`` file, loaded the first time a run needs it."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._facts: RigFacts | None = None

    def facts(self) -> RigFacts:
        if self._facts is None:
            from ppcdm_ctrl.model.params import load_rig

            self._facts = RigFacts.from_rig(load_rig(self.path), f"--rig {self.path}")
        return self._facts


# --- entry point ---------------------------------------------------------------------------


def load_runs(
    paths: Sequence[str | Path], rig: RigSource, schema: TickSchema = TICK_SCHEMA
) -> list[RunData]:
    """Every run named, in order, each sim run's baseline (named by its meta) just before it;
    recordings are read with *schema*'s series.

    :raises ConfigError: naming the file, when a run is missing, of an unknown kind, empty, or
        has no time column.
    """
    given = [Path(p) for p in paths]
    for p in given:
        _kind(p)  # every argument checked before any long load
    wanted = {p.resolve() for p in given}
    order: list[tuple[Path, str | None]] = []
    for p in given:
        if _kind(p) == "sim":
            base, why = _baseline_of(p)
            if base is not None and base.resolve() not in wanted:
                wanted.add(base.resolve())
                order.append((base, why))
        order.append((p, None))
    runs = []
    for p, why in order:
        if _kind(p) == "sim":
            loaded = [load_sim_csv(p, rig)]
        else:
            groups = recording_groups(p)
            loaded = [load_recording(p, rig, files, len(groups) > 1, schema) for files in groups]
        if why:
            loaded[0].notes.insert(0, why)
        runs.extend(loaded)
    _unique_labels(runs)
    return runs


def _kind(p: Path) -> str:
    if p.is_dir():
        return "recording"
    if not p.exists():
        raise ConfigError(p, ["no such file or directory"])
    if p.suffix.lower() == ".csv":
        return "sim"
    if p.suffix.lower() == ".arrows":
        return "recording"
    raise ConfigError(
        p,
        [
            f"unknown kind of run {p.suffix or '(no extension)'!r}: give a .csv written by "
            "'ppcdm sim --out', a .arrows recording, or a directory of .arrows files"
        ],
    )


def _unique_labels(runs: list[RunData]) -> None:
    """Legend names must tell runs apart: add the file name where two would be the same."""
    for _ in range(2):
        counts: dict[str, int] = {}
        for r in runs:
            counts[r.label] = counts.get(r.label, 0) + 1
        for r in runs:
            if counts[r.label] > 1 and r.path.name not in r.label:
                r.label = f"{r.label} [{r.path.name}]"
    seen: dict[str, int] = {}
    for r in runs:
        n = seen.get(r.label, 0)
        seen[r.label] = n + 1
        if n:
            r.label = f"{r.label} #{n + 1}"


# --- sim CSVs ------------------------------------------------------------------------------


def read_meta(csv_path: Path) -> tuple[dict, Path]:
    """The sidecar of a sim CSV (empty if there is none) and its path.

    :raises ConfigError: when the sidecar exists but is not a JSON object.
    """
    from ppcdm_ctrl.tools.sim_output import meta_path

    path = meta_path(csv_path)
    if not path.exists():
        return {}, path
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(path, [f"cannot read the run's metadata: {exc}"]) from None
    if not isinstance(doc, dict):
        raise ConfigError(path, ["the run's metadata must be a JSON object"])
    return doc, path


def _baseline_of(csv_path: Path) -> tuple[Path | None, str | None]:
    meta, meta_file = read_meta(csv_path)
    name = meta.get("baseline")
    if not isinstance(name, str) or not name:
        return None, None
    base = csv_path.parent / name
    if not base.is_file():
        return None, None  # load_sim_csv notes it on the run itself
    return base, (
        f"baseline (without PP-PCDM) included automatically: {meta_file.name} names it "
        f"as the baseline of {csv_path.name}"
    )


def load_sim_csv(path: Path, rig: RigSource) -> RunData:
    """A ``ppcdm sim --out`` CSV and its sidecar.

    :raises ConfigError: when the file is not a readable CSV, has no rows or no ``t_s``.
    """
    import pyarrow as pa
    import pyarrow.csv as pacsv

    try:
        table = pacsv.read_csv(str(path))
    except (pa.ArrowInvalid, OSError) as exc:
        raise ConfigError(path, [f"not a readable CSV: {exc}"]) from None
    if "t_s" not in table.column_names:
        raise ConfigError(path, ["no t_s column: is this a CSV written by 'ppcdm sim --out'?"])
    if table.num_rows == 0:
        raise ConfigError(path, ["the CSV holds no rows"])
    cols = _numeric_columns(table)
    t = cols.pop("t_s")
    keep = np.isfinite(t)
    if not keep.any():
        raise ConfigError(path, ["t_s holds no finite time"])
    meta, meta_file = read_meta(path)
    controller = meta.get("controller") if isinstance(meta.get("controller"), str) else None
    run = RunData(
        label=_sim_label(path, controller),
        path=path,
        kind="sim",
        t_s=t[keep] - t[keep][0],
        controller=controller,
        meta=meta,
    )
    for col, (name, scale) in SIM_COLUMNS.items():
        if col in cols:
            run.series[name] = cols[col][keep] * scale
            run.sources[name] = f"simulated truth ({col})"
    run.details["source"] = "ppcdm sim" + (f" ({meta_file.name})" if meta else ", no .meta.json")
    for key in ("scenario", "controller", "seed", "duration_s"):
        if key in meta:
            run.details[key] = str(meta[key])
    if meta.get("baseline"):
        base = path.parent / str(meta["baseline"])
        run.details["baseline"] = str(meta["baseline"])
        if not base.is_file():
            run.notes.append(
                f"the baseline {meta['baseline']} named by {meta_file.name} is missing"
            )
    weight = meta.get("weight_n")
    if isinstance(weight, int | float) and weight > 0:
        run.weight_n, run.weight_source = float(weight), meta_file.name
    else:
        facts = rig.facts()
        run.weight_n, run.weight_source = facts.weight_n, facts.source
        run.notes.append(f"payload weight from {facts.source}: the run has no weight_n in its meta")
    if isinstance(meta.get("metrics"), dict) and meta["metrics"]:
        run.metrics = dict(meta["metrics"])
        run.metrics_source = f"from {meta_file.name} (computed by ppcdm sim)"
    else:
        run.metrics = compute_metrics(run)
        run.metrics_source = "computed from the CSV"
    if controller == "none":
        run.notes.append("anti-swing cables detached (the crane without PP-PCDM): tensions 0")
    return run


def _sim_label(path: Path, controller: str | None) -> str:
    if controller is None:
        return path.stem
    if controller == "none":
        return "none (without PP-PCDM)"
    return f"{controller} (PP-PCDM)"


# --- recordings ----------------------------------------------------------------------------


def recording_groups(path: Path) -> list[list[Path]]:
    """The daemon runs a recording path holds, each its files in order: a file is one; a
    directory's files are grouped by ``ppcdm.run_id`` (ordered by ``ppcdm.file_seq``); files
    without a run id (recorded before run ids) are one more group, in name order, joined as
    before (gaps between them shortened, and said).

    :raises ConfigError: a directory without ``.arrows`` files.
    """
    if not path.is_dir():
        return [[path]]
    from ppcdm_ctrl.recording.writer import read_schema, schema_metadata

    files = sorted(path.glob("*.arrows"))
    if not files:
        raise ConfigError(path, ["the directory holds no .arrows recording files"])
    groups: dict[str, list[tuple[int, Path]]] = {}
    for f in files:
        meta = schema_metadata(read_schema(f))
        run_id = meta.get(META_RUN_ID) or "(no run id)"
        seq = int(meta.get(META_FILE_SEQ, "0") or 0)
        groups.setdefault(run_id, []).append((seq, f))
    return [[f for _, f in sorted(g)] for g in groups.values()]


def load_recording(
    path: Path,
    rig: RigSource,
    files: list[Path] | None = None,
    one_of_many: bool = False,
    schema: TickSchema = TICK_SCHEMA,
) -> RunData:
    """One daemon run of a recording: *files* (default: all of *path*'s, see
    :func:`recording_groups`), joined in order; each series *schema* maps a column to is read
    from the first of its columns the recording holds.

    :raises ConfigError: naming the file, when it is unreadable, holds no ticks or no ``t_s``.
    """
    if files is None:
        files = [f for group in recording_groups(path) for f in group]
    parts, notes, metadata = _read_parts(path, files)
    names: list[str] = []
    for _, cols in parts:
        names.extend(n for n in cols if n not in names)
    t_parts: list[np.ndarray] = []
    shortened = 0
    for _, cols in parts:
        t = cols["t_s"]
        if t_parts:
            gap = t[0] - t_parts[-1][-1]
            if not 0.0 < gap <= MAX_FILE_GAP_S:
                # the daemon was stopped between the files, or its clock restarted
                t = t - t[0] + t_parts[-1][-1] + MAX_FILE_GAP_S
                shortened += 1
        t_parts.append(t)
    if shortened:
        notes.append(
            f"{shortened} gap(s) between files longer than {MAX_FILE_GAP_S:g} s (or a clock "
            f"restart) shortened to {MAX_FILE_GAP_S:g} s: time is recording time"
        )
    data = {
        n: np.concatenate([cols.get(n, np.full(len(cols["t_s"]), np.nan)) for _, cols in parts])
        for n in names
        if n != "t_s"
    }
    t = np.concatenate(t_parts)
    run = RunData(label="", path=path, kind="recording", t_s=t - t[0], notes=notes)
    run.details["source"] = "daemon recording"
    run.details["files"] = ", ".join(f.name for f, _ in parts)
    run.details["start (monotonic clock)"] = f"{t[0]:.3f} s"
    if len(t) > 1:
        run.details["tick rate"] = f"{1.0 / float(np.median(np.diff(t))):.1f} Hz"
    for key, value in metadata.items():
        if key not in CONFIG_KEYS and key not in PER_FILE_KEYS:
            run.details[key] = value if len(value) <= 200 else value[:200] + " ..."
    facts = _facts(path, metadata, rig, run.notes)
    mapping = RECORDING_COLUMNS if schema is TICK_SCHEMA else schema.series()
    for name, options in mapping.items():
        for col, how in options:
            if col in data and np.isfinite(data[col]).any():
                run.series[name] = data[col]
                run.sources[name] = f"{how} ({col})"
                break
    if run.sources.get("theta_x_rad", "").startswith("estimated"):
        run.notes.append("swing angles are the estimator's: the recording has no measured angles")
    _derive(run, data, facts)
    run.label = path.name if path.is_dir() else path.stem
    if one_of_many:  # a directory of several runs: each is named by its first file
        run.label = files[0].stem
    if facts.source == FROM_RECORDING and facts.law:  # --rig's law need not be the recorded one
        run.controller = facts.law
        run.label += f" ({facts.law})"
    run.weight_n, run.weight_source = facts.weight_n, facts.source
    run.metrics = compute_metrics(run)
    run.metrics_source = "computed from the recording (whole recording, every state)"
    return run


def _read_parts(path: Path, files: list[Path]):
    import pyarrow as pa

    from ppcdm_ctrl.recording.writer import read_recording_checked

    parts, notes = [], []
    metadata: dict[str, str] = {}
    configs: set[str] = set()
    run_ids: set[bytes] = set()
    for f in files:
        try:
            table, torn = read_recording_checked(f)
        except (OSError, pa.ArrowInvalid) as exc:
            raise ConfigError(f, [f"cannot read the recording: {exc}"]) from None
        if torn:
            notes.append(
                f"{f.name} ends in a torn batch (a crash mid-write): its last ticks are lost"
            )
        if table.num_rows == 0:
            if len(files) == 1:
                raise ConfigError(
                    f, ["the recording holds no ticks (empty, or not an Arrow stream)"]
                )
            notes.append(f"{f.name}: holds no ticks, skipped")
            continue
        if "t_s" not in table.column_names:
            raise ConfigError(f, ["the recording has no t_s column"])
        cols = _numeric_columns(table)
        keep = np.isfinite(cols["t_s"])
        if not keep.any():
            raise ConfigError(f, ["t_s holds no finite time"])
        parts.append((f, {k: v[keep] for k, v in cols.items()}))
        md = table.schema.metadata or {}
        for k, v in md.items():
            key = k.decode("utf-8", "replace")
            if key.startswith("ppcdm.") and key not in metadata:
                metadata[key] = v.decode("utf-8", "replace")
        raw = next((md[k.encode()] for k in CONFIG_KEYS if k.encode() in md), None)
        if raw is not None:
            configs.add(raw.decode("utf-8", "replace"))
        run_id = md.get(META_RUN_ID.encode())
        if run_id is not None:
            run_ids.add(run_id)
    if not parts:
        raise ConfigError(path, ["no file of the recording holds any ticks"])
    if len(configs) > 1:
        notes.append("the rig config differs between the files: the first file's is used")
    if len(run_ids) > 1:
        notes.append(f"{len(run_ids)} daemon runs (ppcdm.run_id) concatenated in file-name order")
    return parts, notes, metadata


def _numeric_columns(table) -> dict[str, np.ndarray]:
    """Every column that converts to float (nulls become NaN); others are left out."""
    out = {}
    for name in table.column_names:
        col = table.column(name)
        try:
            out[name] = np.asarray(col.to_numpy(zero_copy_only=False), dtype=float).copy()
        except (TypeError, ValueError):
            continue
        if col.null_count:
            out[name][np.asarray(col.is_null().to_numpy(zero_copy_only=False))] = np.nan
    return out


def _facts(path: Path, metadata: dict[str, str], rig: RigSource, notes: list[str]) -> RigFacts:
    """Rig values from the recording's config metadata, else from ``--rig``."""
    key = next((k for k in CONFIG_KEYS if k in metadata), None)
    raw = metadata.get(key) if key else None
    if raw is not None:
        from ppcdm_ctrl.model.config_loader import load_model
        from ppcdm_ctrl.model.params import Rig

        try:
            data = json.loads(raw)
            if not isinstance(data, dict):
                raise ValueError("not a JSON object")
            return RigFacts.from_rig(load_model(Rig, f"{path.name} {key}", data), FROM_RECORDING)
        except (ValueError, ConfigError) as exc:
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            facts = rig.facts()
            notes.append(
                f"the recording's {key} metadata is not usable ({first}): "
                f"rig values from {facts.source}"
            )
            return facts
    facts = rig.facts()
    notes.append(
        f"rig values (geometry, drum radius, weight) from {facts.source}: "
        "the recording holds no config"
    )
    return facts


def _derive(run: RunData, data: dict[str, np.ndarray], facts: RigFacts) -> None:
    """Deck-plane payload position, cable lengths and speeds from what the recording holds."""
    from ppcdm_ctrl.model.geometry import crane_points

    n = len(run.t_s)
    held = {}
    for name, value, what in (
        ("H_m", facts.hoist_m, "hoist length H"),
        ("slew_rad", facts.slew_rad, "slew angle"),
        ("luff_rad", facts.luff_rad, "luff angle"),
    ):
        if run.has(name):
            held[name] = _fill(run.series[name])
        else:
            held[name] = np.full(n, value)
            run.notes.append(
                f"{what} not recorded: the config's {value:.4g} is used ({facts.source})"
            )
    geo: dict[int, np.ndarray] = {}  # cable length of a straight cable to the payload
    if run.has("theta_x_rad", "theta_y_rad"):
        tx, ty = run.series["theta_x_rad"], run.series["theta_y_rad"]
        e, n1, n2, n3 = crane_points(facts.geometry, held["slew_rad"], held["luff_rad"])
        h = held["H_m"]
        # eq. 14: u_S = [sin tx, cos tx sin ty, -cos tx cos ty]; s = E + H u_S (ship frame)
        s = e + h[:, None] * np.stack(
            (np.sin(tx), np.cos(tx) * np.sin(ty), -np.cos(tx) * np.cos(ty)), axis=-1
        )
        how = (
            f"derived: s = E + H u_S (eq. 14) from the {run.sources['theta_x_rad'].split(' ')[0]} "
            "angles, the hoist length and the crane geometry"
        )
        run.series["x_deck_m"], run.series["y_deck_m"] = s[:, 0], s[:, 1]
        run.sources["x_deck_m"] = run.sources["y_deck_m"] = how
        geo = {
            i: np.linalg.norm(tip - s, axis=-1) for i, tip in zip(CABLES, (n1, n2, n3), strict=True)
        }
    r = facts.drum_radius_m
    winch_t = data.get("winch_t_s")  # time of the winch sample in use: NaN before the first
    for i in CABLES:
        drum = data.get(f"drum{i}_rad")
        if drum is not None and winch_t is not None:
            drum = np.where(np.isfinite(winch_t), drum, np.nan)
        if drum is not None and np.isfinite(drum).any():
            anchor = np.isfinite(drum) & np.isfinite(geo.get(i, np.full(n, np.nan)))
            if anchor.any():
                k = int(np.argmax(anchor))
                run.series[f"L{i}_m"] = geo[i][k] + r * (drum - drum[k])
                run.sources[f"L{i}_m"] = (
                    f"drum: L = L(t0) + r (phi - phi(t0)), r = {r:g} m, L(t0) from the angles"
                )
            else:
                run.series[f"L{i}_m"] = r * (drum - drum[np.isfinite(drum)][0])
                run.sources[f"L{i}_m"] = (
                    f"drum: paid-out length since the start r (phi - phi0), r = {r:g} m"
                )
            run.series[f"L{i}_rate_m_s"] = _sample_rate(r * drum, run.t_s, winch_t)
            run.sources[f"L{i}_rate_m_s"] = f"drum: r dphi/dt (drum{i}_rad), r = {r:g} m"
            continue
        if i in geo:
            run.series[f"L{i}_m"] = geo[i]
            run.sources[f"L{i}_m"] = "derived: |N_i - s|, a straight cable to the payload (§5)"
        cmd = data.get(f"v{i}_cmd_m_s")
        if cmd is not None and np.isfinite(cmd).any():
            run.series[f"L{i}_rate_m_s"] = cmd
            run.sources[f"L{i}_rate_m_s"] = f"commanded (v{i}_cmd_m_s)"


def _fill(a: np.ndarray) -> np.ndarray:
    """NaNs replaced by the last finite value before them (the first finite one at the start)."""
    a = np.array(a, dtype=float)
    ok = np.isfinite(a)
    if ok.all():
        return a
    idx = np.where(ok, np.arange(len(a)), 0)
    np.maximum.accumulate(idx, out=idx)
    out = a[idx]
    out[: int(np.argmax(ok))] = a[ok][0]
    return out


def _sample_rate(y: np.ndarray, t: np.ndarray, sample_t: np.ndarray | None) -> np.ndarray:
    """dy/dt from the sensor's own samples, not the ticks that hold one sample several times.

    A tick carries a new sample where the sample's time stamp (*sample_t*, if recorded) or else
    the value changes; the derivative over those samples (against their own time stamps when
    recorded) is interpolated onto every tick.
    """
    ok = np.isfinite(y)
    if sample_t is not None:
        ok &= np.isfinite(sample_t)
        key = np.where(ok, sample_t, np.nan)
    else:
        key = np.where(ok, y, np.nan)
    idx = np.flatnonzero(ok)
    if idx.size < 2:
        return np.full_like(y, np.nan)
    fresh = np.concatenate(([True], key[idx][1:] != key[idx][:-1]))
    idx = idx[fresh]
    if idx.size < 2:
        return np.where(ok, 0.0, np.nan)
    stamps = sample_t[idx] if sample_t is not None else t[idx]
    with np.errstate(divide="ignore", invalid="ignore"):
        rate = np.gradient(y[idx], stamps)
    out = np.interp(t, t[idx], rate)
    out[~ok] = np.nan
    return out
