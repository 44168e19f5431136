"""Cost of the CAN backend's hot paths, without a bus: the receive thread's frame handlers (one
per TPDO of the scale rig) and the tick's ``read()`` (copy the cache into the snapshot) and
``write()`` (pack and send one RPDO per drive and the SYNC, on a bus whose ``send`` does
nothing).

Each is timed with ``perf_counter_ns`` over ``--n`` calls after a warm-up, gc frozen and
disabled (as in the daemon); printed: median and p99 in microseconds. The backend is built as
the registry builds it (``CanBackend.from_rig`` on config/rig.yaml) and its health checks are
given a live-looking network, so ``read()`` runs its full path.

    .venv/bin/python benchmarks/bench_can_backend.py [--n 20000] [--json]
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import time
from types import SimpleNamespace

import can
import numpy as np

from hal.canopen import profile as p
from hal.canopen.backend import CanBackend
from hal.types import DriveCommand, DriveMode, SensorSnapshot
from ppcdm_ctrl.model.params import load_rig

RIG_FILE = os.path.join(os.path.dirname(__file__), "..", "config", "rig.yaml")


class NullBus(can.BusABC):
    """A bus that takes every frame and sends nothing."""

    def __init__(self) -> None:
        super().__init__(channel="null")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        pass

    def _recv_internal(self, timeout):
        return None, False


def _backend() -> CanBackend:
    backend = CanBackend.from_rig(load_rig(RIG_FILE), bus=NullBus())
    # the rated torque configure() reads from 0x6076 (the layout-driven backend needs it)
    take = getattr(backend, "_take_rated_torques", None)
    if take is not None:
        take(dict.fromkeys(p.DRIVE_IDS, p.RATED_TORQUE_MNM / 1000.0))
    backend.network = SimpleNamespace(  # type: ignore[assignment]
        notifier=SimpleNamespace(exception=None, stopped=False)
    )
    backend._heartbeat = SimpleNamespace(alive=True, stop=lambda: None)  # type: ignore[assignment]
    backend.cache.handlers()
    now = time.monotonic()
    for nid in p.ALL_IDS:
        backend.cache.heartbeat_s[nid] = now + 1e6  # never stale during the run
    backend.active = True
    return backend


def _frames() -> list[tuple[str, int, bytearray]]:
    out = []
    for nid in p.DRIVE_IDS:
        tpdo1, tpdo2 = p.drive_tpdo1(nid), p.drive_tpdo2(nid)
        out.append((f"drive {nid} tpdo1", tpdo1.cob_id, tpdo1.codec.pack(0x27, 1666, -1234)))
        out.append((f"drive {nid} tpdo2", tpdo2.cob_id, tpdo2.codec.pack(81920)))
    values = {
        p.INCLINOMETER_ID: (1234, -2345),
        p.LOAD_CELL_ID: (300, 310, 290, 3900),
        p.SHIP_MOTION_ID: (120, -80, 15, -7),
        p.CRANE_ENCODER_ID: (10000, 1200, 6000),
    }
    for nid, lay in p.SENSOR_TPDOS.items():
        out.append((f"sensor {nid} tpdo1", lay.cob_id, lay.codec.pack(*values[nid])))
    return [(name, cob, bytearray(data)) for name, cob, data in out]


def _time(fn, n: int) -> tuple[float, float]:
    for _ in range(min(n, 2000)):
        fn()
    samples = np.empty(n)
    clock = time.perf_counter_ns
    for i in range(n):
        t0 = clock()
        fn()
        samples[i] = clock() - t0
    return float(np.median(samples)) / 1000.0, float(np.percentile(samples, 99)) / 1000.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20000, help="calls per measurement")
    ap.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    args = ap.parse_args()
    backend = _backend()
    table = backend.cache.handlers()
    snap = SensorSnapshot()
    cmd = DriveCommand(enable=True, mode=DriveMode.TORQUE, torque_n_m=[0.4, 0.5, 0.6])
    results: dict[str, tuple[float, float]] = {}
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        for name, cob, data in _frames():
            handler = table[cob]
            results[name] = _time(lambda h=handler, c=cob, d=data: h(c, d, 0.0), args.n)
        for _name, cob, data in _frames():
            table[cob](cob, data, 0.0)  # every value present for read()
        results["read()"] = _time(lambda: backend._read_internal(0.0, snap), args.n)
        results["write()"] = _time(lambda: backend._write_internal(0.0, cmd), args.n)
    finally:
        gc.enable()
    assert snap.drives_ok, snap.drive_fault
    assert abs(snap.theta_x_rad - 1.234 * np.pi / 180) < 1e-9, snap.theta_x_rad
    drive_frames = [v[0] for k, v in results.items() if k.startswith("drive")]
    sensor_frames = [v[0] for k, v in results.items() if k.startswith("sensor")]
    summary = {
        "drive_frame_median_us": float(np.mean(drive_frames)),
        "sensor_frame_median_us": float(np.mean(sensor_frames)),
        "read_median_us": results["read()"][0],
        "write_median_us": results["write()"][0],
    }
    if args.json:
        print(json.dumps({"calls": {k: list(v) for k, v in results.items()}, **summary}))
        return
    print(f"{'call':<22}{'median us':>10}{'p99 us':>10}")
    for name, (med, p99) in results.items():
        print(f"{name:<22}{med:>10.2f}{p99:>10.2f}")
    for key, value in summary.items():
        print(f"{key}: {value:.2f}")


if __name__ == "__main__":
    main()
