"""Control quality of every standard scenario, without PP-PCDM, with ACAT and with position hold.

Each scenario (Table 4 5° and 10°, sea states 1-3, the push of Fig. 25) is run open loop with
the anti-swing cables detached (``run_scenario``: the crane "without PP-PCDM") and in the offline
closed loop with each law (``run_closed_loop``), on ``config/rig.yaml`` as it is: sensor noise,
quantisation and delay on, the drives' torque and speed limits and the supervisor's limits on.
Metrics are the plant's truth (``compute_metrics``, reductions by ``add_reductions``).

One table is printed, one row per scenario x controller, and below it the paper's reported
figures (docs/model.md, the paper's figures) for comparison. Its *controlled* spaces use Δx·Δy/2
instead of π/4·Δx·Δy (docs/model.md, deviations), which inflates its space reductions; ηS* gives
ours in the paper's convention (controlled Δx·Δy/2 against uncontrolled π/4·Δx·Δy) so the two
can be set side by side.

Runs are spread over ``--workers`` processes (default 2); the whole run's wall time is printed.

``--config FILE`` runs on another rig file or overlay instead (e.g. ``config/mpc.yaml``).

Run: .venv/bin/python benchmarks/control_quality.py [--scenarios a,b] [--out results.json]
     [--config config/mpc.yaml]
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import sys
import time

import numpy as np

from ppcdm_ctrl.model.params import load_rig

RIG_FILE = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "config", "rig.yaml"))
SCENARIOS = ("table4-5deg", "table4-10deg", "sea-state-1", "sea-state-2", "sea-state-3", "push")
CONTROLLERS = ("none", "acat", "hold", "mpc")
# How the controller reaches the rig. "direct" = the sim-direct HAL backend in-process; "bus" =
# the same law through the CAN backend against the emulated CANopen devices on python-can's
# virtual bus (ppcdm_ctrl.tools.hil, lockstep clock).
TRANSPORTS = ("direct", "bus")
SETTLE_DEG = 1.0  # push scenario: settled once both swing angles stay below this

# The paper's reported figures (docs/model.md, the paper's figures); fractions in %.
PAPER = [
    (
        "Table 5, scale model, 5° case (compare table4-5deg)",
        "θx p-p 13.94° -> 4.67° (66.50 %), θy 15.24° -> 6.28° (58.79 %), "
        "space 506.5 -> 44.6 cm² (91.19 %; 86.2 % with π/4 for the controlled space too)",
    ),
    (
        "Table 5, scale model, 10° case (compare table4-10deg)",
        "θx p-p 23.62° -> 7.93° (66.43 %), θy 28.34° -> 11.77° (58.47 %), "
        "space 1583.7 -> 141.9 cm² (91.04 %; ~85.9 % with π/4, if the same Δx·Δy/2 is behind it)",
    ),
    (
        "simulation, experimental group (compare the sea states)",
        "θx [−21.37°, 24.00°] -> [−0.88°, 0.91°] (96.05 %), θy [−23.79°, 23.16°] -> "
        "[−0.27°, 0.41°] (98.55 %), space 4836 -> 1.86 cm² (99.96 %; 99.94 % with π/4)",
    ),
    (
        "simulation, control group 1 / conclusion",
        "angle 94.65 % / 95.37 %, space 99.89 %; conclusion: angle > 89.86 %, space > 99.56 %",
    ),
    (
        "simulation, cables and lifting cable (Figs. 14-17)",
        "cable speeds up to [−0.33, 0.31], [−0.88, 0.86], [−0.79, 0.78] m/s (I, II, III); "
        "lifting-cable tension [−221.3, −196.0] N without, [−174.6, −67.7] N with tension assist "
        "(docs/model.md, deviations: a swinging pendulum gives about [179, 230] N)",
    ),
    (
        "external push, Fig. 25 (compare push)",
        "peak θy 25° -> 5.45° (paper: 74.2 %; 1 − 5.45/25 = 78.2 %), settled after half a "
        "period instead of ~22 s",
    ),
]


# --- one run (in a worker process) ---------------------------------------------------------
def _json_safe(v):
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _json_safe(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_json_safe(x) for x in v]
    if isinstance(v, np.generic):
        return _json_safe(v.item())
    return v


def _active_mask(t: np.ndarray, transitions) -> np.ndarray:
    """Rows of the truth record (times *t*) at which the supervisor was in ACTIVE."""
    from ppcdm_ctrl.control.supervisor import State

    mask = np.zeros(t.shape, dtype=bool)
    since = None
    for tr in transitions:
        if tr.target == State.ACTIVE:
            since = tr.t_s
        elif tr.source == State.ACTIVE and since is not None:
            mask |= (t >= since - 1e-12) & (t < tr.t_s - 1e-12)
            since = None
    if since is not None:
        mask |= t >= since - 1e-12
    return mask


def _settle_time(t: np.ndarray, tx: np.ndarray, ty: np.ndarray, t_from: float) -> float | None:
    """Seconds from *t_from* until both angles stay below SETTLE_DEG; None if never in the run."""
    after = t >= t_from
    big = after & (np.maximum(np.abs(tx), np.abs(ty)) > math.radians(SETTLE_DEG))
    if not big.any():
        return 0.0
    last = int(np.flatnonzero(big)[-1])
    if last >= t.size - 1:
        return None
    return float(t[last + 1] - t_from)


def _use_rig_file(path: str) -> None:
    """The rig file (or overlay) of this process' runs (``--config``; a pool's initializer)."""
    global RIG_FILE
    RIG_FILE = path


def run_job(job: tuple[str, str, str]) -> dict:
    """One scenario x controller x transport; returns plain (picklable, JSON-able) data."""
    from sim_plant.metrics import compute_metrics
    from sim_plant.observe import TRUTH_INDEX
    from sim_plant.run import run_scenario
    from sim_plant.scenario import load_scenario

    name, controller, transport = job
    rig = load_rig(RIG_FILE)
    sc = load_scenario(name)
    t0 = time.perf_counter()
    out: dict = {"scenario": name, "controller": controller, "transport": transport}
    if controller == "none":
        res = run_scenario(rig, sc)
        record, metrics = res.record, dict(res.metrics)
        out["transitions"] = []
        out["left_active"] = None
    else:
        from ppcdm_ctrl.control.supervisor import State
        from ppcdm_ctrl.tools.offline import run_closed_loop

        if transport == "bus":
            from ppcdm_ctrl.tools.hil import run_hil

            run = run_hil(rig, sc, controller, clocking="sync")
        else:
            run = run_closed_loop(rig, sc, controller)
        record = run.record
        metrics = compute_metrics(record, rig.weight_n, True, t_from_s=sc.metrics_from_s)
        out["transitions"] = [
            [t.t_s, t.source.name, t.target.name, t.cause] for t in run.transitions
        ]
        out["left_active"] = [
            [t.t_s, t.target.name, t.cause] for t in run.transitions if t.source == State.ACTIVE
        ]
        out["state_end"] = run.controller.supervisor.state.name
        out["controller_counts"] = dict(run.controller.counts)
        out["law_counts"] = run.controller.law_counts
        mask = _active_mask(record[:, TRUTH_INDEX["t_s"]], run.transitions)
        tens = record[:, [TRUTH_INDEX[f"T{i}_N"] for i in (1, 2, 3)]]
        if mask.any():
            out["active_s"] = float(np.count_nonzero(mask) * sc.physics_dt_s)
            out["active_tension_min_n"] = float(np.min(tens[mask]))
            out["active_tension_max_n"] = float(np.max(tens[mask]))
        out["cable_peak_tension_n"] = [float(v) for v in np.max(tens, axis=0)]
    out["wall_s"] = time.perf_counter() - t0
    ix = TRUTH_INDEX
    t = record[:, ix["t_s"]]
    tx, ty = record[:, ix["theta_x_rad"]], record[:, ix["theta_y_rad"]]
    out["peak_abs_theta_x_deg"] = float(np.max(np.abs(tx)) * 180 / math.pi)
    out["peak_abs_theta_y_deg"] = float(np.max(np.abs(ty)) * 180 / math.pi)
    if sc.push is not None:
        out["push_start_s"] = sc.push.start_s
        out["settle_s"] = _settle_time(t, tx, ty, sc.push.start_s)
    out["metrics"] = metrics
    return _json_safe(out)


# --- the table -----------------------------------------------------------------------------
def _pct(v) -> str:
    """Percent of a fraction; '-' when not applicable, 'n/a' when undefined (baseline 0)."""
    if v is None:
        return "-"
    return f"{100 * v:.1f}" if math.isfinite(v) else "n/a"


def _space_paper(base: dict, m: dict) -> float | None:
    """Reduction with the controlled space as Δx·Δy/2 (the paper's; docs/model.md, deviations)."""
    x, y = m["x_deck_range_cm"], m["y_deck_range_cm"]
    s_with = (x[1] - x[0]) * (y[1] - y[0]) / 2.0
    s0 = base["swing_space_cm2"]
    return (s0 - s_with) / s0 if s0 else None


def _speeds(m: dict) -> str:
    return "/".join(
        f"{max(abs(m[f'L{i}_rate_range_m_s'][0]), abs(m[f'L{i}_rate_range_m_s'][1])):.2f}"
        for i in (1, 2, 3)
    )


def _left(r: dict, notes: list[str]) -> str:
    left = r.get("left_active")
    if left is None:
        return "-"
    if not left:
        return "no"
    notes.append(
        f"[{len(notes) + 1}] {r['scenario']} {r['controller']}: "
        + "; ".join(f"{t:.2f} s -> {tgt}: {cause}" for t, tgt, cause in left)
        + f" (state at end: {r.get('state_end')})"
    )
    return f"yes {len(left)}x [{len(notes)}]"


# (header, width, cell(row, notes)) - one entry per column.
COLUMNS = [
    ("scenario", 13, lambda r, n: r["scenario"]),
    ("ctrl", 5, lambda r, n: r["controller"]),
    ("θx p-p°", 8, lambda r, n: f"{r['metrics']['theta_x_pp_deg']:.2f}"),
    ("θy p-p°", 8, lambda r, n: f"{r['metrics']['theta_y_pp_deg']:.2f}"),
    ("S cm²", 8, lambda r, n: f"{r['metrics']['swing_space_cm2']:.1f}"),
    ("ηθx %", 6, lambda r, n: _pct(r["metrics"].get("eta_theta_x"))),
    ("ηθy %", 6, lambda r, n: _pct(r["metrics"].get("eta_theta_y"))),
    ("ηS %", 6, lambda r, n: _pct(r["metrics"].get("eta_space"))),
    ("ηS* %", 6, lambda r, n: _pct(r.get("eta_space_paper"))),
    (
        "Tpeak I/II/III N",
        16,
        lambda r, n: (
            "/".join(f"{v:.0f}" for v in r["cable_peak_tension_n"])
            if "cable_peak_tension_n" in r
            else "-"
        ),
    ),
    (
        "T ACTIVE min..max",
        17,
        lambda r, n: (
            f"{r['active_tension_min_n']:.1f}..{r['active_tension_max_n']:.1f}"
            if "active_tension_min_n" in r
            else "-"
        ),
    ),
    (
        "T lift N",
        13,
        lambda r, n: (
            "[{:.0f}, {:.0f}]".format(*r["metrics"]["lift_tension_range_n"])
            + ("!" if r["metrics"].get("lifting_cable_slack") else "")
        ),
    ),
    ("|L'| I/II/III m/s", 17, lambda r, n: _speeds(r["metrics"])),
    ("slack", 5, lambda r, n: str(r["metrics"].get("slack_events", "-"))),
    ("left ACTIVE", 12, _left),
    ("via", 6, lambda r, n: r["transport"]),
    ("wall s", 6, lambda r, n: f"{r['wall_s']:.1f}"),
]


def format_table(rows: list[dict]) -> tuple[str, list[str]]:
    notes: list[str] = []
    head = " ".join(f"{h:>{w}}" if i > 1 else f"{h:<{w}}" for i, (h, w, _) in enumerate(COLUMNS))
    lines = [head, "-" * len(head)]
    prev = None
    for r in rows:
        if prev is not None and r["scenario"] != prev:
            lines.append("")
        prev = r["scenario"]
        cells = []
        for i, (_, w, cell) in enumerate(COLUMNS):
            c = cell(r, notes)
            cells.append(f"{c:>{w}}" if i > 1 else f"{c:<{w}}")
        lines.append(" ".join(cells))
    return "\n".join(lines), notes


def _cost(job: tuple[str, str, str]) -> float:
    """Rough relative cost, to start the longest runs first."""
    long = job[0].startswith("sea-state")
    return (2.0 if long else 1.0) * (2.5 if job[1] != "none" else 1.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default=",".join(SCENARIOS), help="comma-separated names")
    ap.add_argument("--out", metavar="results.json", help="write every run's figures as JSON")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--no-bus", action="store_true", help="skip the runs through the CAN bus")
    ap.add_argument(
        "--controllers",
        default=",".join(CONTROLLERS),
        help=f"comma-separated laws (default {','.join(CONTROLLERS)}; none is always run)",
    )
    ap.add_argument("--bus-only", action="store_true", help="skip the direct runs of the laws")
    ap.add_argument("--config", default=RIG_FILE, help="rig file or overlay (default rig.yaml)")
    args = ap.parse_args()
    _use_rig_file(os.path.abspath(args.config))
    wall0 = time.perf_counter()
    names = [n for n in args.scenarios.split(",") if n]
    rig = load_rig(RIG_FILE)
    s, w, lim = rig.sensors, rig.winch, rig.controller.limits
    print(
        f"rig {RIG_FILE}: swing-angle noise {s.swing_angle.noise_std:g}° / res "
        f"{s.swing_angle.resolution:g}° / delay {1e3 * s.swing_angle.delay_s:g} ms, load-cell "
        f"noise {s.load_cell.noise_std:g} N, ship-motion noise {s.ship_motion.noise_std:g}°; "
        f"winch torque limit {w.torque_limit_n_m:g} N m, speed limit "
        f"{w.speed_limit_rad_s * w.drum_radius_m:g} m/s; "
        f"T in [{lim.t_min_n:g}, {lim.t_max_n:g}] N, "
        f"lift <= {lim.lift_fraction:g} mg, cable speed cmd <= {lim.max_cable_speed_m_s:g} m/s; "
        f"tension loop {rig.controller.tension_loop.mode}, assist "
        f"{'on' if rig.controller.assist.enabled else 'off'}"
    )
    if s.swing_angle.noise_std <= 0 or s.load_cell.noise_std <= 0:
        print("WARNING: sensor noise is off in this rig file")
    transports = TRANSPORTS if not args.no_bus else ("direct",)
    # the open-loop crane has no bus: its one run is the baseline of both transports
    laws = [c for c in args.controllers.split(",") if c and c != "none"]
    unknown = sorted(set(laws) - set(CONTROLLERS))
    if unknown:
        ap.error(f"--controllers: {', '.join(unknown)} not allowed: use {', '.join(CONTROLLERS)}")
    if args.bus_only:
        transports = ("bus",)
    jobs = [(n, "none", "direct") for n in names]
    jobs += [(n, c, tr) for n in names for c in laws for tr in transports]
    order = sorted(jobs, key=_cost, reverse=True)
    results: dict[tuple[str, str, str], dict] = {}
    ctx = mp.get_context("spawn")
    with ctx.Pool(args.workers, initializer=_use_rig_file, initargs=(RIG_FILE,)) as pool:
        for r in pool.imap_unordered(run_job, order):
            key = (r["scenario"], r["controller"], r["transport"])
            results[key] = r
            print(
                f"  done {key[0]} / {key[1]} in {r['wall_s']:.1f} s "
                f"({len(results)}/{len(jobs)}, {time.perf_counter() - wall0:.0f} s)",
                file=sys.stderr,
                flush=True,
            )
    from sim_plant.metrics import add_reductions

    rows = []
    for job in jobs:
        r = results[job]
        base = results[(job[0], "none", "direct")]
        if job[1] != "none":
            add_reductions(base["metrics"], r["metrics"])
            r["eta_space_paper"] = _space_paper(base["metrics"], r["metrics"])
        rows.append(r)
    table, notes = format_table(rows)
    print()
    print(table)
    print(
        "\nηS* = space reduction in the paper's convention (controlled Δx·Δy/2 vs uncontrolled "
        "π/4·Δx·Δy, docs/model.md); ηS uses π/4 for both. T ACTIVE = min..max TRUE cable tension "
        "while the supervisor was ACTIVE; Tpeak over the whole run; |L'| = peak cable speed; "
        "T lift '!' = the lifting cable went slack (run outside the model); 'n/a' = the "
        "uncontrolled value is 0 (e.g. no x swing in the push)."
    )
    for line in notes:
        print(line)
    pushes = [r for r in rows if "settle_s" in r]
    if pushes:
        print(f"\npush (settled = both angles stay below {SETTLE_DEG:g}° after the push starts):")
        base_peak = {
            r["scenario"]: r["peak_abs_theta_y_deg"] for r in pushes if r["controller"] == "none"
        }
        for r in pushes:
            b = base_peak.get(r["scenario"])
            red = (
                ""
                if r["controller"] == "none" or not b
                else (f", reduction {100 * (1 - r['peak_abs_theta_y_deg'] / b):.1f} %")
            )
            settle = (
                "not within the run" if r["settle_s"] is None else f"after {r['settle_s']:.2f} s"
            )
            print(
                f"  {r['scenario']} {r['controller']:5s}: peak |θy| "
                f"{r['peak_abs_theta_y_deg']:.2f}°{red}; settled {settle}"
            )
    print("\nthe paper's reported figures (docs/model.md):")
    for label, text in PAPER:
        print(f"  {label}:\n      {text}")
    wall = time.perf_counter() - wall0
    print(f"\nwhole run: {len(jobs)} runs on {args.workers} workers, wall time {wall:.1f} s")
    if args.out:
        doc = {
            "rig": RIG_FILE,
            "wall_s": wall,
            "workers": args.workers,
            "runs": rows,
            "paper": dict(PAPER),
        }
        with open(args.out, "w", encoding="utf-8") as fh:
            json.dump(_json_safe(doc), fh, indent=1, sort_keys=True)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
