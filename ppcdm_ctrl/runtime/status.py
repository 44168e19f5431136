"""``ppcdm status``: the running daemon's state, asked over its control socket
(:mod:`ppcdm_ctrl.runtime.control_socket`), and its short human-readable form.

The document is built from values the loop already keeps (read without locking: floats and
small tuples).
"""

from __future__ import annotations

from pathlib import Path

from ppcdm_ctrl.runtime.control_socket import STATUS, request


def query(path: str | Path, timeout_s: float = 2.0) -> dict:
    """The daemon's status document.

    :raises OSError: no daemon listening there (or no permission).
    """
    return request(path, STATUS, timeout_s)


def format_status(doc: dict) -> str:
    """A short human-readable view of a status document."""
    armed = "armed" if doc.get("armed") else "disarmed"
    latched = f"LATCHED: {doc.get('latch_cause')}" if doc.get("latched") else "no fault latched"
    health = doc.get("health", {})
    lines = [
        f"state        {doc.get('state')}   ({doc.get('cause')})",
        f"drives       {armed}; {latched}",
        f"health       bus {'ok' if health.get('bus_healthy') else 'NOT HEALTHY'}, "
        f"HAL errors read {health.get('hal_read_errors', 0)} / write "
        f"{health.get('hal_write_errors', 0)}, recording {health.get('recording', '?')}",
        f"uptime       {doc.get('uptime_s', 0):.1f} s   law {doc.get('law')}",
        f"loop         {doc.get('rate_hz', 0):.1f} Hz target, {doc.get('ticks')} ticks, "
        f"{doc.get('overruns')} overruns ({doc.get('skipped_cycles')} cycles skipped)",
    ]
    lat = doc.get("latency_us", {})
    comp = doc.get("compute_us", {})
    wake = {k: lat.get(k, float("nan")) for k in ("p50", "p99", "p999", "max")}
    lines.append(
        "wake-up      p50 {p50:.0f} us  p99 {p99:.0f} us  p99.9 {p999:.0f} us  "
        "max {max:.0f} us".format(**wake)
    )
    lines.append(
        "tick time    p50 {p50:.0f} us  p99 {p99:.0f} us  max {max:.0f} us".format(
            **{k: comp.get(k, float("nan")) for k in ("p50", "p99", "max")}
        )
    )
    t = doc.get("tension_n", [])
    lines.append(
        "tensions     "
        + "  ".join(f"{v:6.1f} N" for v in t)
        + f"   lifting {doc.get('lift_tension_n', float('nan')):.1f} N"
    )
    sw = doc.get("swing_deg", [])
    lines.append("swing        " + "  ".join(f"{v:+.2f} deg" for v in sw))
    lines.append(f"recording    {doc.get('recorded')} rows, {doc.get('dropped')} dropped")
    bus = health.get("bus") or {}
    for nid, node in (bus.get("nodes") or {}).items():
        age = node.get("heartbeat_age_ms")
        extra = "; ".join(x for x in (node.get("emcy"), node.get("fault")) if x)
        lines.append(
            f"node {nid:>3}     {node.get('kind', '?'):<14} {node.get('nmt', '?'):<16} "
            f"heartbeat {'-' if age is None else f'{age:.0f} ms'} ago"
            + (f"   {extra}" if extra else "")
        )
    if bus.get("frames"):
        f = bus["frames"]
        lines.append(
            "frames       " + ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in f.items())
        )
    if bus.get("another_master"):
        lines.append(f"bus          {bus['another_master']}")
    if doc.get("active_faults"):
        lines.append("faults       " + "; ".join(doc["active_faults"]))
    lines.append("transitions:")
    lines.extend(f"  {t}" for t in doc.get("transitions", []))
    return "\n".join(lines)
