"""Wake-up latency of the daemon's loop next to cyclictest, in one run.

For 200 Hz and 1 kHz, idle and with the other core busy, ``--seconds`` each (``--minutes`` for
the issue's long run), one after the other on the same CPU:

* ``ours``: ``FixedRateLoop`` + ``MonotonicClock()`` (sleep to 200 µs before the deadline, then
  spin), with the daemon's real-time set-up: ``setup_realtime(80, cpu)`` (SCHED_FIFO 80, pinned,
  mlockall, timer slack 1 ns) and ``freeze_gc()``; an empty tick;
* ``ours-sleep``: the same with ``MonotonicClock(spin_s=0)`` (absolute sleeps only), the
  like-for-like comparison with cyclictest, which sleeps with ``clock_nanosleep``;
* ``cyclictest``: rt-tests' ``cyclictest -m -p80 -i <period> -D <s> -q -h <max> -a <cpu> -t 1``
  (Debian: ``apt-get install -y rt-tests``); percentiles from its histogram.

Each of ours runs in a child process, so that this process (and the busy process it spawns
on the other CPU, ``python -c 'while True: pass'``) stays at normal priority.

Latency is wake-up time minus deadline. ``late>T`` counts wake-ups later than one period;
``overruns`` / ``skipped`` are the loop's own counts (ticks that ended after the next
deadline, deadlines skipped because of them); cyclictest has no such counts.

Run: .venv/bin/python benchmarks/bench_wakeup.py [--seconds 10 | --minutes 10] [--rates 200,1000]
     [--no-sleep-variant] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import time

import numpy as np

PRIORITY = 80
HIST_MAX_US = 20000  # cyclictest histogram range (1 µs buckets); beyond it: overflows


def empty_tick(t_now: float, dt: float) -> bool:
    return True


# --- the child process: one run of our loop ----------------------------------------------------
def worker(rate_hz: float, seconds: float, cpu: int, spin_us: float) -> dict:
    from ppcdm_ctrl.runtime.clock import MonotonicClock
    from ppcdm_ctrl.runtime.loop import FixedRateLoop
    from ppcdm_ctrl.runtime.realtime import freeze_gc, setup_realtime, thaw_gc

    period = 1.0 / rate_hz
    n = round(seconds * rate_hz)
    rep = setup_realtime(PRIORITY, cpu)
    loop = FixedRateLoop(period, MonotonicClock(spin_s=spin_us * 1e-6), empty_tick, history=n)
    freeze_gc()
    try:
        loop.run(max_ticks=n)
    finally:
        thaw_gc()
    lat_us = loop.latencies_s() * 1e6
    st = loop.stats()
    out = summarise(lat_us, period * 1e6)
    out.update(overruns=st.overruns, skipped=st.skipped_cycles, realtime=rep.steps)
    return out


def summarise(lat_us: np.ndarray, period_us: float) -> dict:
    p50, p99, p999 = np.percentile(lat_us, (50.0, 99.0, 99.9))
    return {
        "samples": int(lat_us.size),
        "p50": float(p50),
        "p99": float(p99),
        "p999": float(p999),
        "max": float(lat_us.max()),
        "late": int(np.count_nonzero(lat_us > period_us)),
    }


def run_ours(rate_hz: float, seconds: float, cpu: int, spin_us: float) -> dict:
    cmd = [
        sys.executable,
        os.path.abspath(__file__),
        "--worker",
        f"{rate_hz},{seconds},{cpu},{spin_us}",
    ]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=seconds * 3 + 120)
    if r.returncode != 0:
        raise RuntimeError(f"worker failed ({r.returncode}): {r.stderr.strip()}")
    return json.loads(r.stdout.strip().splitlines()[-1])


# --- cyclictest --------------------------------------------------------------------------------
def run_cyclictest(exe: str, rate_hz: float, seconds: float, cpu: int) -> dict:
    period_us = round(1e6 / rate_hz)
    cmd = [
        exe,
        "-m",
        f"-p{PRIORITY}",
        "-i",
        str(period_us),
        "-D",
        str(max(1, round(seconds))),
        "-q",
        "-h",
        str(HIST_MAX_US),
        "-a",
        str(cpu),
        "-t",
        "1",
    ]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=seconds * 3 + 120)
    if r.returncode != 0:
        raise RuntimeError(f"cyclictest failed ({r.returncode}): {r.stderr.strip()}")
    return parse_cyclictest(r.stdout, period_us)


def parse_cyclictest(text: str, period_us: float) -> dict:
    """Percentiles from cyclictest's histogram (``-h``): lines ``<us> <count>``."""
    counts = np.zeros(HIST_MAX_US + 1, dtype=np.int64)
    for line in text.splitlines():
        m = re.fullmatch(r"(\d{6})\s+(\d+)(?:\s+.*)?", line.strip())
        if m and int(m.group(1)) <= HIST_MAX_US:
            counts[int(m.group(1))] += int(m.group(2))

    def field(name: str) -> int:
        m = re.search(rf"# {name}:\s*(\d+)", text)
        return int(m.group(1)) if m else 0

    overflows = field("Histogram Overflows")
    total = int(counts.sum()) + overflows
    if total == 0:
        raise RuntimeError(f"no samples in cyclictest's output:\n{text}")
    cum = np.cumsum(counts)

    def pct(q: float) -> float:
        k = int(np.searchsorted(cum, q / 100.0 * total))
        return float(k) if k <= HIST_MAX_US else float("inf")

    late = int(counts[int(period_us) + 1 :].sum()) + overflows
    return {
        "samples": total,
        "p50": pct(50.0),
        "p99": pct(99.0),
        "p999": pct(99.9),
        "max": float(field("Max Latencies")),
        "late": late,
        "overruns": None,
        "skipped": None,
    }


# --- load --------------------------------------------------------------------------------------
def start_busy(cpu: int) -> subprocess.Popen:
    p = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    os.sched_setaffinity(p.pid, {cpu})
    return p


def stop_busy(p: subprocess.Popen | None) -> None:
    if p is not None:
        p.kill()
        p.wait()


# --- main --------------------------------------------------------------------------------------
def fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.1f}" if v != float("inf") else f">{HIST_MAX_US}"
    return str(v)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="per run (default 10)")
    ap.add_argument("--minutes", type=float, help="per run, overrides --seconds (issue: 10)")
    ap.add_argument("--rates", default="200,1000", help="loop rates in Hz (default 200,1000)")
    ap.add_argument("--no-sleep-variant", action="store_true", help="skip ours-sleep")
    ap.add_argument("--json", metavar="FILE", help="write every figure as JSON")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        rate, secs, cpu, spin = args.worker.split(",")
        print(json.dumps(worker(float(rate), float(secs), int(cpu), float(spin))))
        return 0

    seconds = args.minutes * 60.0 if args.minutes else args.seconds
    rates = [float(r) for r in args.rates.split(",")]
    cpus = sorted(os.sched_getaffinity(0))
    cpu = cpus[-1]
    busy_cpu = cpus[0] if len(cpus) > 1 else cpu
    exe = shutil.which("cyclictest")
    print(f"# kernel {os.uname().release}, CPUs {cpus}; measuring on CPU {cpu}, load on {busy_cpu}")
    print(f"# load average at start {os.getloadavg()[0]:.2f} (other users of the machine count)")
    print(f"# {seconds:g} s per run, SCHED_FIFO {PRIORITY}, empty tick")
    if exe is None:
        print("# cyclictest not found: apt-get install -y rt-tests; running ours only")
    variants = [("ours", 200.0)] + ([] if args.no_sleep_variant else [("ours-sleep", 0.0)])
    results = []
    realtime = None
    for rate in rates:
        for load in ("idle", "busy"):
            busy = start_busy(busy_cpu) if load == "busy" else None
            try:
                time.sleep(0.5)
                for name, spin in variants:
                    r = run_ours(rate, seconds, cpu, spin)
                    realtime = r.pop("realtime")
                    results.append({"rate_hz": rate, "load": load, "what": name, **r})
                    print(f"  done {rate:g} Hz {load} {name}", file=sys.stderr)
                if exe is not None:
                    r = run_cyclictest(exe, rate, seconds, cpu)
                    results.append({"rate_hz": rate, "load": load, "what": "cyclictest", **r})
                    print(f"  done {rate:g} Hz {load} cyclictest", file=sys.stderr)
            finally:
                stop_busy(busy)
    print(f"# real-time set-up of our runs: {realtime}")
    head = ["rate", "load", "what", "samples", "p50 us", "p99 us", "p99.9 us", "max us"]
    head += ["late>T", "overruns", "skipped"]
    rows = [
        [
            f"{r['rate_hz']:g} Hz",
            r["load"],
            r["what"],
            *(fmt(r[k]) for k in ("samples", "p50", "p99", "p999", "max", "late")),
            fmt(r["overruns"]),
            fmt(r["skipped"]),
        ]
        for r in results
    ]
    widths = [max(len(h), *(len(row[i]) for row in rows)) for i, h in enumerate(head)]
    print("  ".join(h.rjust(w) for h, w in zip(head, widths, strict=True)))
    for row in rows:
        print("  ".join(c.rjust(w) for c, w in zip(row, widths, strict=True)))
    if exe is not None:
        print("ratio of our p99 to cyclictest's p99:")
        for rate in rates:
            for load in ("idle", "busy"):
                sel = {r["what"]: r for r in results if r["rate_hz"] == rate and r["load"] == load}
                ct = sel["cyclictest"]["p99"]
                parts = [
                    f"{name} {sel[name]['p99'] / ct:.2f}" if ct > 0 else f"{name} n/a"
                    for name, _ in variants
                ]
                print(f"  {rate:g} Hz {load}: " + ", ".join(parts))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"seconds": seconds, "realtime": realtime, "results": results}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
