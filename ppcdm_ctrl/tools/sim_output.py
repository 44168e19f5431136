"""What ``ppcdm sim --out X.csv`` writes beside the CSV, and where: the ``X.meta.json`` sidecar
(scenario, controller, seed, weight, metrics) and, with ``--compare``, the run without PP-PCDM
as ``X-none.csv``. ``ppcdm report`` finds them by the same names."""

from __future__ import annotations

import json
import math
from pathlib import Path


def meta_path(csv_path: str | Path) -> Path:
    """The sidecar of a run's CSV: ``X.csv`` -> ``X.meta.json``."""
    return Path(csv_path).with_suffix(".meta.json")


def baseline_path(csv_path: str | Path) -> Path:
    """Where ``--compare`` writes the run without PP-PCDM: ``X.csv`` -> ``X-none.csv``."""
    p = Path(csv_path)
    return p.with_name(f"{p.stem}-none{p.suffix}")


def write_outputs(out, rig, scenario, runs, metrics, controller: str) -> list[Path]:
    """Write the run's CSV and its ``.meta.json`` sidecar (and the baseline's, if compared).

    The sidecar names the scenario, controller, seed, duration, payload weight and the run's
    metrics, so ``ppcdm report`` can label and tabulate the run without the simulator. Returns
    the paths written, in order.
    """
    written: list[Path] = []

    def one(path: Path, name: str, extra: dict[str, object]) -> None:
        runs[name].write_csv(path)
        doc = {
            "source": "ppcdm sim",
            "scenario": scenario.name,
            "controller": name,
            "seed": scenario.seed,
            "duration_s": scenario.duration_s,
            "weight_n": rig.weight_n,
            "metrics": finite_json(metrics[name]),
            **extra,
        }
        meta = meta_path(path)
        meta.write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n", encoding="utf-8")
        written.extend((path, meta))

    out = Path(out)
    extra: dict[str, object] = {}
    if controller != "none" and "none" in runs:
        base = baseline_path(out)
        one(base, "none", {})
        extra["baseline"] = base.name
    one(out, controller, extra)
    return written


def finite_json(d):
    """JSON has no NaN: undefined figures become null (in nested lists and mappings too)."""
    if isinstance(d, dict):
        return {k: finite_json(v) for k, v in d.items()}
    if isinstance(d, list | tuple):
        return [finite_json(v) for v in d]
    if isinstance(d, float) and not math.isfinite(d):
        return None
    return d
