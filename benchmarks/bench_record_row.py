"""Cost of the daemon's per-tick recording row: the schema's generated row builder against the
hand-written tuple it replaced, in one run, on the same tick.

Both sides do all of ``Daemon._record`` but the queue: read the loop's latency/compute figures
for the tick and build the 49-value tuple. ``legacy_record`` is the hand-written body as it was
before the tick schema (``ppcdm_ctrl/recording/schema.py``), verbatim but for ``self``;
``schema_record`` is ``Daemon._record``'s body now. The inputs are a real controller's after a
few ticks of a synthetic sensor stream, and both rows are checked to be equal, value for value
(NaN equal to NaN), before anything is timed.

Timed with ``timeit`` (``--number`` calls per repeat), the two sides alternating in each of
``--repeat`` repeats so a load change on the shared machine hits both. Prints the best ns per
row of each, the ratio schema / legacy of the bests and the median of the per-repeat ratios.

Run: .venv/bin/python benchmarks/bench_record_row.py [--number 20000] [--repeat 40]
"""

from __future__ import annotations

import argparse
import math
import statistics
import timeit

from hal.types import SensorSnapshot
from ppcdm_ctrl.control.controller import Controller
from ppcdm_ctrl.model.params import Rig
from ppcdm_ctrl.recording.schema import TICK_SCHEMA, build_row
from ppcdm_ctrl.runtime.clock import SimulatedClock
from ppcdm_ctrl.runtime.loop import FixedRateLoop

_FLAG_VALUES = tuple(float(i) for i in range(8))  # as the daemon had it


class _Self:
    """What ``Daemon._record`` reads of ``self``."""

    def __init__(self, controller: Controller, loop: FixedRateLoop) -> None:
        self.controller = controller
        self.loop = loop


def legacy_record(self, now, dt, snap, cmd, events):
    """The row as ``Daemon._record`` built it by hand before the schema."""
    ctl = self.controller
    rec = ctl.last
    loop = self.loop
    i = (loop.ticks - 1) % len(loop._latency_s) if loop.ticks else 0
    tension = snap.tension_n
    drum = snap.drum_angle_rad
    target = rec.target_tension_n
    torque = cmd.torque_n_m
    speed = cmd.cable_speed_m_s
    force = rec.force_demand_n
    return (
        now,
        float(ctl.supervisor.state),
        snap.theta_x_rad,
        snap.theta_y_rad,
        rec.theta_x_rad,
        rec.theta_y_rad,
        rec.rate_x_rad_s,
        rec.rate_y_rad_s,
        tension[0],
        tension[1],
        tension[2],
        snap.lift_tension_n,
        target[0],
        target[1],
        target[2],
        torque[0],
        torque[1],
        torque[2],
        speed[0],
        speed[1],
        speed[2],
        force[0],
        force[1],
        rec.gamma,
        snap.roll_rad,
        snap.pitch_rad,
        snap.hoist_m,
        snap.slew_rad,
        snap.luff_rad,
        float(loop._latency_s[i]) if loop.ticks else math.nan,
        float(loop._compute_s[i]) if loop.ticks else math.nan,
        float(loop.ticks),
        dt,
        _FLAG_VALUES[events],
        snap.swing_t_s,
        snap.load_t_s,
        snap.ship_t_s,
        snap.crane_t_s,
        snap.winch_t_s,
        snap.roll_rate_rad_s,
        snap.pitch_rate_rad_s,
        drum[0],
        drum[1],
        drum[2],
        1.0 if snap.drives_ok else 0.0,
        1.0 if cmd.enable else 0.0,
        float(cmd.mode),
        rec.assist_n,
        snap.drive_fault,
    )


def schema_record(self, now, dt, snap, cmd, events):
    """The row as ``Daemon._record`` builds it now (its body but the queue)."""
    loop = self.loop
    n = loop.ticks
    if n:
        i = (n - 1) % len(loop._latency_s)
        latency, compute = float(loop._latency_s[i]), float(loop._compute_s[i])
    else:
        latency = compute = math.nan
    return build_row(now, dt, snap, cmd, self.controller.last, n, latency, compute, events)


def _inputs():
    """A controller, loop, snapshot and command as after a few ticks of a plausible rig."""
    rig = Rig()
    ctl = Controller(rig)
    snap = SensorSnapshot()
    state = {"cmd": None}

    def tick(now: float, dt: float) -> bool:
        snap.swing_t_s, snap.theta_x_rad, snap.theta_y_rad = now, 0.01 * math.sin(now), 0.002
        snap.load_t_s, snap.lift_tension_n = now, 0.95 * rig.weight_n
        snap.tension_n[:] = [15.0, 15.2, 14.9]
        snap.ship_t_s, snap.roll_rad, snap.pitch_rad = now, 0.02, 0.01
        snap.roll_rate_rad_s, snap.pitch_rate_rad_s = 0.001, -0.001
        snap.crane_t_s, snap.hoist_m, snap.slew_rad, snap.luff_rad = now, 1.0, 0.0, 1.0
        snap.winch_t_s, snap.drives_ok, snap.drive_fault = now, True, ""
        snap.drum_angle_rad[:] = [0.1 * now, -0.1 * now, 0.05 * now]
        state["cmd"] = ctl.tick(now, dt, snap)
        return True

    loop = FixedRateLoop(1.0 / rig.controller.rate_hz, SimulatedClock(10.0), tick)
    ctl.start(10.0)
    loop.run(max_ticks=50)
    return _Self(ctl, loop), 10.25, 0.005, snap, state["cmd"], 0


def _same(a: tuple, b: tuple) -> bool:
    return len(a) == len(b) and all(
        x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y))
        for x, y in zip(a, b, strict=True)
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--number", type=int, default=20_000, help="calls per repeat")
    ap.add_argument("--repeat", type=int, default=40, help="repeats")
    args = ap.parse_args()
    inputs = _inputs()
    old, new = legacy_record(*inputs), schema_record(*inputs)
    if not _same(old, new) or len(new) != len(TICK_SCHEMA):
        raise SystemExit("the rows differ: the benchmark would compare different work")
    best = {"legacy": math.inf, "schema": math.inf}
    ratios = []
    for _ in range(args.repeat):
        t = {}
        for name, fn in (("legacy", legacy_record), ("schema", schema_record)):
            t[name] = timeit.timeit("fn(*a)", globals={"fn": fn, "a": inputs}, number=args.number)
            best[name] = min(best[name], t[name] / args.number)
        ratios.append(t["schema"] / t["legacy"])
    print(f"row of {len(new)} values, {args.repeat} repeats x {args.number} calls each side:")
    for name in best:
        print(f"  {name:7s} best {best[name] * 1e9:7.0f} ns/row")
    print(
        f"  ratio schema / legacy: {best['schema'] / best['legacy']:.3f} (best vs best), "
        f"{statistics.median(ratios):.3f} (median of the paired repeats, "
        f"range {min(ratios):.3f}..{max(ratios):.3f})"
    )


if __name__ == "__main__":
    main()
