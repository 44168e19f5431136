"""Bus load of the rig's CANopen traffic at 100, 200 and 500 Hz, at 1 Mbit/s and 500 kbit/s.

Computed from the PDO layout in ``hal.canopen.profile`` (frames per cycle and their data
lengths): a CAN 2.0A frame with n data bytes is 47 + 8n bits plus 3 bits of inter-frame space,
and bit stuffing adds at most floor((34 + 8n - 1) / 4) bits. With ``--measure`` it also counts
the frames a hardware-in-the-loop run really puts on python-can's virtual bus, as a check of
the count (target from the issue: <= 30 % at 200 Hz and 1 Mbit/s).

    python benchmarks/bench_bus_load.py [--measure]
"""

from __future__ import annotations

import argparse

from hal.canopen import profile as p


def frame_bits(n_bytes: int, worst_stuffing: bool) -> int:
    """Bits on the wire of one CAN 2.0A data frame with *n_bytes*, inter-frame space included."""
    bits = 47 + 8 * n_bytes + 3
    if worst_stuffing:
        bits += (34 + 8 * n_bytes - 1) // 4
    return bits


def cycle_frames() -> list[tuple[str, int, float]]:
    """(name, data bytes, frames per cycle) of one control cycle."""
    frames: list[tuple[str, int, float]] = [("SYNC", 0, 1.0)]
    for nid in p.DRIVE_IDS:
        frames.append((f"RPDO1 drive {nid}", p.drive_rpdo1(nid).length, 1.0))
        frames.append((f"TPDO1 drive {nid}", p.drive_tpdo1(nid).length, 1.0))
        frames.append(
            (f"TPDO2 drive {nid}", p.drive_tpdo2(nid).length, 1.0 / p.POSITION_EVERY_N_SYNC)
        )
    for nid, lay in p.SENSOR_TPDOS.items():
        frames.append((f"TPDO1 sensor {nid}", lay.length, 1.0))
    return frames


def heartbeat_bits_per_s(worst: bool) -> float:
    """Heartbeats of every node (1 byte each, HEARTBEAT_PERIOD_MS)."""
    return len(p.ALL_IDS) * frame_bits(1, worst) * 1000.0 / p.HEARTBEAT_PERIOD_MS


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--measure", action="store_true", help="also count frames in a HIL run")
    args = ap.parse_args()
    frames = cycle_frames()
    per_cycle = sum(n for _, _, n in frames)
    hb = p.HEARTBEAT_PERIOD_MS
    print(f"frames per control cycle: {per_cycle:.1f} (+ heartbeats every {hb} ms)")
    print(f"{'rate':>6} {'bitrate':>9} {'load, no stuffing':>18} {'load, worst stuffing':>21}")
    for rate in (100, 200, 500):
        for bitrate in (1_000_000, 500_000):
            loads = []
            for worst in (False, True):
                bits = rate * sum(n * frame_bits(b, worst) for _, b, n in frames)
                bits += heartbeat_bits_per_s(worst)
                loads.append(100.0 * bits / bitrate)
            print(f"{rate:>4} Hz {bitrate // 1000:>6} k {loads[0]:>17.1f}% {loads[1]:>20.1f}%")
    if args.measure:
        from benchmarks.hil_measure import count_frames_per_cycle

        measured = count_frames_per_cycle()
        print(f"measured on the virtual bus: {measured:.2f} frames per cycle")
        print(f"computed from the profile:   {per_cycle:.2f} frames per cycle")


if __name__ == "__main__":
    main()
