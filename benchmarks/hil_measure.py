"""Timing of the controller through the CAN bus, measured on the wire (python-can ``virtual``).

A third bus on the same channel timestamps every frame. From those stamps:

* frames per control cycle (checks the count ``bench_bus_load.py`` computes);
* sensor-to-command latency: from the arrival of the inclinometer's TPDO to the first drive
  RPDO sent after it (the command computed from it); the target is under one cycle;
* deadline misses (overruns) of the controller's loop.

    python benchmarks/hil_measure.py [--seconds 300] [--scenario table4-5deg] [--law hold]
"""

from __future__ import annotations

import argparse
import threading
import uuid

import can
import numpy as np

from hal.canopen import profile as p
from ppcdm_ctrl.model.params import Rig
from ppcdm_ctrl.tools.hil import run_hil
from sim_plant.scenario import load_scenario


class _Stamps(can.Listener):
    def __init__(self) -> None:
        self.rows: list[tuple[float, int]] = []
        self.lock = threading.Lock()

    def on_message_received(self, msg: can.Message) -> None:
        with self.lock:
            self.rows.append((msg.timestamp, msg.arbitration_id))


def measure(seconds: float, scenario: str, law: str, clocking: str = "realtime") -> dict:
    rig = Rig()
    sc = load_scenario(scenario)
    sc = sc.model_copy(update={"duration_s": max(seconds, 2.0)})
    channel = f"ppcdm-measure-{uuid.uuid4().hex[:8]}"
    tap = can.Bus(interface="virtual", channel=channel)
    stamps = _Stamps()
    notifier = can.Notifier(tap, [stamps], timeout=0.1)
    try:
        run = run_hil(rig, sc, law, clocking=clocking, channel=channel)
    finally:
        notifier.stop()
        tap.shutdown()
    rows = np.array(stamps.rows)
    t, ids = rows[:, 0], rows[:, 1].astype(int)
    syncs = np.count_nonzero(ids == p.SYNC_COB_ID)
    per_cycle_ids = np.isin(
        ids,
        [p.SYNC_COB_ID]
        + [p.drive_rpdo1(n).cob_id for n in p.DRIVE_IDS]
        + [p.drive_tpdo1(n).cob_id for n in p.DRIVE_IDS]
        + [p.drive_tpdo2(n).cob_id for n in p.DRIVE_IDS]
        + [lay.cob_id for lay in p.SENSOR_TPDOS.values()],
    )
    frames_per_cycle = np.count_nonzero(per_cycle_ids) / max(syncs, 1)
    sensor = t[ids == p.INCLINOMETER_TPDO.cob_id]
    rpdo = t[ids == p.drive_rpdo1(p.DRIVE_IDS[0]).cob_id]
    idx = np.searchsorted(rpdo, sensor, side="right")
    ok = idx < rpdo.size
    latency = rpdo[idx[ok]] - sensor[ok]
    st = run.loop.stats()
    period = 1.0 / rig.controller.rate_hz
    return {
        "seconds": float(t[-1] - t[0]) if t.size else 0.0,
        "syncs": int(syncs),
        "frames_per_cycle": float(frames_per_cycle),
        "latency_median_ms": float(np.median(latency) * 1e3),
        "latency_p99_ms": float(np.percentile(latency, 99) * 1e3),
        "latency_max_ms": float(np.max(latency) * 1e3),
        "period_ms": period * 1e3,
        "overruns": st.overruns,
        "skipped_cycles": st.skipped_cycles,
        "ticks": st.ticks,
        "wake_p99_us": st.latency_p99_s * 1e6,
        "states": [f"{tr.source.name}->{tr.target.name}: {tr.cause}" for tr in run.transitions],
    }


def count_frames_per_cycle() -> float:
    """Frames per cycle of a short lockstep run (for bench_bus_load.py --measure)."""
    return measure(3.0, "table4-5deg", "hold", clocking="sync")["frames_per_cycle"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="run length (issue: 300)")
    ap.add_argument("--scenario", default="table4-5deg")
    ap.add_argument("--law", default="hold", choices=("acat", "hold"))
    args = ap.parse_args()
    r = measure(args.seconds, args.scenario, args.law)
    print(f"virtual bus, real time, {r['seconds']:.0f} s, {r['syncs']} SYNCs at 200 Hz")
    print(f"frames per cycle on the wire: {r['frames_per_cycle']:.2f}")
    print(
        f"sensor-to-command latency: median {r['latency_median_ms']:.2f} ms, p99 "
        f"{r['latency_p99_ms']:.2f} ms, max {r['latency_max_ms']:.2f} ms "
        f"(one cycle = {r['period_ms']:.1f} ms)"
    )
    print(
        f"deadline misses: {r['overruns']} overruns ({r['skipped_cycles']} cycles skipped) in "
        f"{r['ticks']} ticks; wake-up p99 {r['wake_p99_us']:.0f} us"
    )
    print("supervisor: " + "; ".join(r["states"]))


if __name__ == "__main__":
    main()
