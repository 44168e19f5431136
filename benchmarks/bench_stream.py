"""The live stream's cost to the control loop: wake-up latency and tick time with 0, 1 and 5
subscribers, in one daemon run.

One demo daemon (``config/demo.yaml``: the emulated rig in a child process, autostart, the
daemon's real-time set-up, recording on, ``daemon.stream_hz`` as given) runs through phases of
``--seconds`` each, in rounds: 0 subscribers, 1, 5, 0, 1, 5, ... Each subscriber is a thread of
this process that reads the stream as ``ppcdm view`` does (and parses every line). The figures
come from the daemon's own recording (every tick's ``latency_s`` and ``compute_s``), split by
the phases' start and end times (the loop's clock is this host's monotonic clock); the first
``--settle`` seconds of each phase are left out. Ratios are to the 0-subscriber phases.

The phases compare like with like only while the rig stays ACTIVE (a SAFE tick costs
differently): the states each phase saw are printed, and a phase that left ACTIVE is flagged.
The emulated rig runs a copy of ``table4-5deg`` that lasts the whole run (the scenario's own
60 s would end the rig mid-run). As in the tests that run the daemon
(tests/support/daemon_harness.py), the supervisor gets more slack than the demo's (sensor
staleness 0.5 s, drive heartbeat 1 s): what is measured here is the stream's cost to the loop,
not the supervisor.

Run: .venv/bin/python benchmarks/bench_stream.py [--seconds 20] [--rounds 2] [--stream-hz 25]
     [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "support"))

from daemon_harness import DaemonProcess, demo_config, write_config  # noqa: E402

from ppcdm_ctrl.control.supervisor import State  # noqa: E402
from ppcdm_ctrl.recording.writer import read_recording  # noqa: E402
from ppcdm_ctrl.runtime.stream import read_lines, subscribe  # noqa: E402

COUNTS = (0, 1, 5)
HEARTBEAT_TIMEOUT_S = 1.0


class Reader(threading.Thread):
    """One subscriber: reads and parses every line until told to stop."""

    def __init__(self, path: str) -> None:
        super().__init__(daemon=True)
        self.sock = subscribe(path)
        self.sock.settimeout(5.0)
        self.ticks = 0
        self.latency_s: list[float] = []  # tick's wall time to arrival here

    def run(self) -> None:
        try:
            for m in read_lines(self.sock):
                if m["type"] == "tick":
                    self.ticks += 1
                    self.latency_s.append(time.time() - m["wall_s"])
        except OSError:
            pass

    def stop(self) -> None:
        self.sock.close()


def figures(lat: np.ndarray, comp: np.ndarray, dt: np.ndarray, period: float) -> dict:
    us = 1e6
    return {
        "ticks": int(lat.size),
        "wake_p50_us": float(np.percentile(lat, 50) * us),
        "wake_p99_us": float(np.percentile(lat, 99) * us),
        "wake_p999_us": float(np.percentile(lat, 99.9) * us),
        "wake_max_us": float(lat.max() * us),
        "tick_p50_us": float(np.percentile(comp, 50) * us),
        "tick_p99_us": float(np.percentile(comp, 99) * us),
        "tick_max_us": float(comp.max() * us),
        "skipped_cycles": int(np.sum(np.maximum(np.round(dt / period) - 1, 0))),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="per phase")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--settle", type=float, default=1.0, help="left out at each phase's start")
    ap.add_argument("--stream-hz", type=float, default=25.0)
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args()

    tmp = Path(tempfile.mkdtemp(prefix="bench-stream-"))
    cfg = demo_config(tmp, duration_s=None, autostart=True, stream_hz=args.stream_hz)
    # the scenario's own duration (60 s) would end the emulated rig mid-run (drive heartbeats
    # lost: SAFE): a copy that lasts the whole run
    scenario = yaml.safe_load((REPO / "config" / "scenarios" / "table4-5deg.yaml").read_text())
    scenario["duration_s"] = 3 * args.rounds * (args.seconds + 1.0) + 120.0
    (tmp / "scenario.yaml").write_text(yaml.safe_dump(scenario))
    cfg["plant"]["scenario"] = str(tmp / "scenario.yaml")
    cfg["hal"]["heartbeat_timeout_s"] = HEARTBEAT_TIMEOUT_S
    config = write_config(tmp / "rig.yaml", cfg)
    period = 1.0 / cfg["controller"]["rate_hz"]
    sock = str(tmp / "status.sock")
    d = DaemonProcess(config, notify_socket=tmp / "notify")
    phases: list[tuple[int, float, float, float]] = []  # (subscribers, t0, t1, arrival p99)
    try:
        d.wait_ready(120.0)
        time.sleep(2.0)
        for _ in range(args.rounds):
            for n in COUNTS:
                readers = [Reader(sock) for _ in range(n)]
                for r in readers:
                    r.start()
                t0 = time.monotonic() + args.settle
                time.sleep(args.seconds)
                t1 = time.monotonic()
                for r in readers:
                    r.stop()
                arrivals = [x for r in readers for x in r.latency_s]
                p99 = float(np.percentile(arrivals, 99)) if arrivals else float("nan")
                phases.append((n, t0, t1, p99))
                time.sleep(0.3)
        d.proc.send_signal(signal.SIGINT)
        d.wait(60.0)
    finally:
        d.close()
    daemon_lines = [x for x in d.lines if "ppcdm: stream: " in x and "rows sent" in x]
    files = sorted((tmp / "rec").glob("ticks-*.arrows"))
    table = pa.concat_tables([read_recording(f) for f in files])
    t = table.column("t_s").to_numpy()
    lat = table.column("latency_s").to_numpy()
    comp = table.column("compute_s").to_numpy()
    dt = table.column("dt_s").to_numpy()
    state = table.column("state").to_numpy()
    out: dict[str, dict] = {}
    for n in COUNTS:
        mask = np.zeros(t.size, dtype=bool)
        for k, t0, t1, _ in phases:
            if k == n:
                mask |= (t >= t0) & (t < t1)
        ok = mask & np.isfinite(lat) & np.isfinite(comp)
        out[str(n)] = figures(lat[ok], comp[ok], dt[ok], period)
        arr = [p for k, _, _, p in phases if k == n and np.isfinite(p)]
        out[str(n)]["arrival_p99_ms"] = max(arr) * 1e3 if arr else float("nan")
        seen = sorted({State(int(x)).name for x in state[mask] if np.isfinite(x)})
        out[str(n)]["states"] = seen
    base = out["0"]
    print(
        f"bench_stream: {args.rounds} rounds x {args.seconds:g} s per phase, stream "
        f"{args.stream_hz:g} Hz, loop {1 / period:g} Hz; recording in {tmp / 'rec'}"
    )
    keys = ("wake_p50_us", "wake_p99_us", "wake_p999_us", "wake_max_us")
    keys += ("tick_p50_us", "tick_p99_us", "tick_max_us")
    print(f"{'subscribers':>11} {'ticks':>6} " + " ".join(f"{k:>13}" for k in keys))
    for n in COUNTS:
        f = out[str(n)]
        print(f"{n:>11} {f['ticks']:>6} " + " ".join(f"{f[k]:>13.0f}" for k in keys))
    for n in COUNTS[1:]:
        f = out[str(n)]
        ratios = " ".join(f"{f[k] / base[k]:>13.2f}" for k in keys)
        print(f"{f'ratio {n}/0':>11} {'':>6} {ratios}")
    for n in COUNTS:
        f = out[str(n)]
        print(
            f"{n} subscribers: skipped cycles {f['skipped_cycles']}, tick -> reader arrival "
            f"p99 {f['arrival_p99_ms']:.1f} ms"
        )
    for n in COUNTS:
        seen = out[str(n)]["states"]
        flag = "" if seen == ["ACTIVE"] else "  <- left ACTIVE: not comparable"
        print(f"{n} subscribers: states {', '.join(seen)}{flag}")
    for line in daemon_lines:
        print("daemon:", line.split("ppcdm: ", 1)[1])
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
