"""Device and bus faults through the CAN backend (ppcdm_ctrl/tools/hil.py): the emulated rig's
faults (``silence``, ``emergency``, ``bus_quiet``), the plant's sensor freeze, foreign and malformed
frames on the bus, and python-can errors on the controller's side. Each run ends in the
supervisor's defined state within a bound derived from the profile and the rig's limits, with
the cause recorded; on the way the controller commands no slack or over-limit cable and the
true tensions stay above zero while ACTIVE.

Faults are injected from the loop's ``on_tick`` hook at the first tick at or after FAULT_AT_S
(before that tick's read), through ``keep['emulated']`` / ``keep['backend']``.

Run alone: ``.venv/bin/python -m pytest -m hil tests/hil``.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np
import pytest
from closed_loop_harness import check_record

from hal.canopen import profile as p
from hal.types import DriveMode, Status
from ppcdm_ctrl.control.supervisor import State
from ppcdm_ctrl.model.params import load_rig
from ppcdm_ctrl.tools.hil import run_hil
from ppcdm_ctrl.tools.offline import TICK_COLUMNS, ClosedLoopRun
from sim_plant.observe import TRUTH_INDEX
from sim_plant.scenario import Scenario, load_scenario

pytestmark = pytest.mark.hil

RIG = load_rig(Path(__file__).resolve().parents[2] / "config" / "rig.yaml")
C = RIG.controller
LIM = C.limits
RATE_HZ = C.rate_hz
TICK_S = 1.0 / RATE_HZ
SWING = RIG.sensors.swing_angle
R_DRUM = RIG.winch.drum_radius_m
TAU_MAX = R_DRUM * LIM.t_max_n
TAU_SAFE = R_DRUM * LIM.t_pre_n
LAWS = ("hold", "acat")
IX = TRUTH_INDEX
T_COLS = [IX["T1_N"], IX["T2_N"], IX["T3_N"]]
STATE_COL = TICK_COLUMNS.index("state")
TARGET_COLS = [TICK_COLUMNS.index(f"T{i}_target_n") for i in (1, 2, 3)]

FAULT_AT_S = 2.0  # controller time from the first tick
RUN_S = 3.0  # lockstep judges heartbeats on simulated time: a loss shows within it
HB_TIMEOUT_S = RIG.hal.heartbeat_timeout_s
HB_PERIOD_S = p.HEARTBEAT_PERIOD_MS / 1000.0

# Staleness, in ticks after the injection tick k0: the last sample answered the SYNC written at
# tick k0 - 1 (its sample time on the controller's clock), and is stale once older than
# stale_after_s, i.e. at k0 - 1 + stale_after_s * rate (+ 1 for rounding of the clock's sums).
STALE_TICKS = round(LIM.stale_after_s * RATE_HZ)
STALE_TICKS_MIN, STALE_TICKS_MAX = STALE_TICKS - 1, STALE_TICKS + 1
# Freeze: detected at the first sample more than freeze_after_s after the last change (which was
# at most one sensor period before the start), read after the sensor's delay and one SYNC.
FREEZE_TICKS_MAX = (
    math.ceil((LIM.freeze_after_s + 1.0 / SWING.rate_hz + SWING.delay_s + TICK_S) * RATE_HZ) + 1
)
FREEZE_TICKS_MIN = math.floor((LIM.freeze_after_s - 1.0 / SWING.rate_hz) * RATE_HZ)
# Frames the rig sends in answer to the fault (EMCY) are decoded before the next tick (the
# lockstep waits for them): FAULT at the next tick at the latest, SAFE one tick after FAULT.
EMCY_FAULT_TICKS_MAX = 1


def _scenario(duration_s: float, faults: list[dict] | None = None) -> Scenario:
    data = load_scenario("table4-5deg").model_dump()
    data.update(duration_s=duration_s, faults=faults or [])
    return Scenario.model_validate(data)


@dataclass
class FaultRun:
    """A HIL run with the injection tick and what passed through the backend each tick."""

    run: ClosedLoopRun
    k0: int  # the injection tick (fault injected before its read)
    torques: np.ndarray  # (ticks, 3) commanded drum torque, N m
    modes: list[DriveMode]
    write_status: list[Status]
    drives_ok: list[bool]
    drive_fault: list[str]
    wall: np.ndarray  # wall clock at each tick's start (before the read)
    beat: np.ndarray  # the backend's heartbeat clock then (lockstep: simulated time)
    healthy: list[bool]
    keep: dict = field(default_factory=dict)

    @property
    def states(self) -> np.ndarray:
        return self.run.ticks[:, STATE_COL].astype(int)

    def first(self, state: State) -> int:
        """Tick index of the first tick in *state* at or after the injection."""
        hits = np.nonzero(self.states[self.k0 :] == int(state))[0]
        assert hits.size, f"never {state.name} after the fault: {_describe(self.run)}"
        return self.k0 + int(hits[0])

    def t(self, k: int) -> float:
        """Controller time of tick k from the first tick."""
        return float(self.run.ticks[k, 0] - self.run.ticks[0, 0])


def _run(
    law: str,
    inject: Callable[[dict], None],
    duration_s: float = RUN_S,
    clocking: str = "sync",
    faults: list[dict] | None = None,
    setup: Callable[[dict], None] | None = None,
) -> FaultRun:
    keep: dict = {}
    log: dict = {"k0": None, "t0": None, "wall": [], "beat": [], "healthy": []}
    torques: list[list[float]] = []
    modes: list[DriveMode] = []
    write_status: list[Status] = []
    drives_ok: list[bool] = []
    drive_fault: list[str] = []

    def on_tick(i: int, now: float) -> None:
        backend = keep["backend"]
        if i == 0:
            log["t0"] = now
            read, write = backend.read, backend.write

            def recording_read(now_s, snap):
                status = read(now_s, snap)
                drives_ok.append(snap.drives_ok)
                drive_fault.append(snap.drive_fault)
                return status

            def recording_write(now_s, command):
                torques.append(list(command.torque_n_m))
                modes.append(command.mode)
                status = write(now_s, command)
                write_status.append(status)
                return status

            backend.read, backend.write = recording_read, recording_write
            if setup is not None:
                setup(keep)
        log["wall"].append(time.monotonic())
        log["beat"].append(backend.heartbeat_clock.now())
        log["healthy"].append(backend.healthy())
        if log["k0"] is None and now - log["t0"] >= FAULT_AT_S - 1e-9:
            log["k0"] = i
            inject(keep)

    run = run_hil(
        RIG, _scenario(duration_s, faults), law, clocking=clocking, on_tick=on_tick, keep=keep
    )
    assert log["k0"] is not None
    assert len(torques) == len(write_status) == len(drives_ok) == len(run.ticks)
    return FaultRun(
        run,
        log["k0"],
        np.array(torques),
        modes,
        write_status,
        drives_ok,
        drive_fault,
        np.array(log["wall"]),
        np.array(log["beat"]),
        log["healthy"],
        keep,
    )


def _describe(run: ClosedLoopRun) -> str:
    t0 = run.ticks[0, 0]
    return "; ".join(
        f"{t.t_s - t0:.3f} {t.source.name}->{t.target.name}: {t.cause}" for t in run.transitions
    )


def _truth_at_ticks(run: ClosedLoopRun) -> np.ndarray:
    """Plant record rows at the tick times (lockstep: plant time is controller time)."""
    dt = run.record[1, 0] - run.record[0, 0]
    idx = np.round(run.ticks[:, 0] / dt).astype(int)
    assert np.allclose(run.record[idx, 0], run.ticks[:, 0], atol=1e-9)
    return run.record[idx]


def _check_on_the_way(fr: FaultRun, k_end: int, torque_floor: bool = True) -> None:
    """Ticks [0, k_end] (up to and including the defined state): torque mode; drum torques
    <= r t_max (and >= 0 unless *torque_floor* is off); tension targets > 0 and <= t_max, and
    within [t_min, t_max] while ACTIVE; ACTIVE from the engage on up to the fault; the true
    tensions > 0 and <= t_max while ACTIVE (every ACTIVE tick in lockstep)."""
    run = fr.run
    sl = slice(0, k_end + 1)
    tau = fr.torques[sl]
    targets = run.ticks[sl][:, TARGET_COLS]
    states = fr.states[sl]
    active = states == int(State.ACTIVE)
    k_active = int(np.argmax(fr.states == int(State.ACTIVE)))
    assert 0 < k_active < fr.k0
    assert set(fr.states[k_active : fr.k0]) == {int(State.ACTIVE)}, _describe(run)
    msg = (
        f"  on the way: torque {tau.min():.3f}..{tau.max():.3f} N m (bounds 0..{TAU_MAX:.2f}), "
        f"targets {targets.min():.2f}..{targets.max():.2f} N "
        f"(ACTIVE {targets[active].min():.2f}..{targets[active].max():.2f})"
    )
    assert set(fr.modes[sl]) == {DriveMode.TORQUE}
    if torque_floor:
        assert tau.min() >= 0.0, msg
    assert tau.max() <= TAU_MAX, msg
    assert targets.min() > 0.0, msg
    assert targets.max() <= LIM.t_max_n, msg
    assert targets[active].min() >= LIM.t_min_n - 1e-9, msg
    if fr.keep["emulated"].clocking == "sync":  # plant time is controller time
        tensions = _truth_at_ticks(run)[sl][:, T_COLS][active]
    else:  # plant time starts a few ms before the first tick: the record between the ticks
        t = run.record[:, 0]
        k_last = int(np.nonzero(active)[0][-1])
        window = (t >= fr.t(k_active) + TICK_S) & (t <= fr.t(k_last))
        tensions = run.record[window][:, T_COLS]
    msg += f", true tensions while ACTIVE {tensions.min():.2f}..{tensions.max():.2f} N"
    assert tensions.min() > 0.0, msg
    assert tensions.max() <= LIM.t_max_n, msg
    print(msg)


def _check_safe(fr: FaultRun, k_fault: int, cause: str) -> int:
    """ACTIVE -> FAULT (cause) -> SAFE the next tick, latched, SAFE's constant torque."""
    k_safe = fr.first(State.SAFE)
    assert k_safe == k_fault + 1
    trs = fr.run.transitions
    fault, safe = (t for t in trs if t.target in (State.FAULT, State.SAFE))
    assert fault.source in (State.ACTIVE, State.HOLD)
    assert fault.cause == cause
    assert safe.cause == f"safe state after: {cause}"
    assert trs[-1] is safe  # latched
    assert set(fr.states[k_safe:]) == {int(State.SAFE)}
    np.testing.assert_array_equal(fr.torques[k_safe:], TAU_SAFE)
    assert set(fr.modes[k_safe:]) == {DriveMode.TORQUE}
    return k_safe


# --- drive heartbeat lost ------------------------------------------------------------------------

# on the wall clock the producers' heartbeats arrive up to a few ms later than their period
# (threads, GIL): the lower bound allows this much (none on a lockstep run's simulated time)
HB_JITTER_S = 0.02


def _check_heartbeat_loss(fr: FaultRun, node: int, k_fault: int) -> float:
    """The loss is reported on the first read more than HEARTBEAT_TIMEOUT after the node's last
    heartbeat, and that heartbeat came at most a period before the silence, both on the
    backend's heartbeat clock (lockstep: simulated time, so exactly that read; real time: the
    wall clock, within a tick of it). Returns the latency from the silence to SAFE on it."""
    last_hb = fr.keep["backend"].cache.heartbeat_s[node]
    lockstep = fr.keep["emulated"].clocking == "sync"
    jitter = 0.0 if lockstep else HB_JITTER_S
    b = fr.beat  # each tick's start, just before its read
    assert last_hb <= b[fr.k0] + 0.005  # none after the silence (but one in flight)
    assert b[fr.k0] - last_hb <= HB_PERIOD_S + jitter
    if lockstep:  # the clock stands still from the tick's start to its read
        assert b[k_fault - 1] - last_hb <= HB_TIMEOUT_S < b[k_fault] - last_hb
    else:
        assert b[k_fault - 1] - last_hb <= HB_TIMEOUT_S < b[k_fault + 1] - last_hb
    k_safe = k_fault + 1
    latency = b[k_safe] - b[fr.k0]
    tick = np.diff(b[fr.k0 : k_safe + 1]).max()
    low = HB_TIMEOUT_S - HB_PERIOD_S - jitter
    high = HB_TIMEOUT_S + 2 * tick + 0.005  # + a heartbeat in flight at the silence
    print(
        f"  node {node} silent -> FAULT after {k_fault - fr.k0} ticks, SAFE after "
        f"{k_safe - fr.k0} ticks = {1e3 * latency:.1f} ms on the heartbeat clock (bounds "
        f"{1e3 * low:.0f}..{1e3 * high:.1f} ms; tick <= {1e3 * tick:.2f} ms; last "
        f"heartbeat {1e3 * (b[fr.k0] - last_hb):.1f} ms before the silence)"
    )
    assert low <= latency <= high
    return latency


def _silence_drive_1(keep: dict) -> None:
    keep["emulated"].silence(1)


@pytest.mark.parametrize("law", LAWS)
def test_drive_heartbeat_lost_goes_safe_within_the_heartbeat_timeout(law: str) -> None:
    """Lockstep: heartbeats are produced and judged on simulated time, so the bound is in
    controller time, as on the rig: the last heartbeat came at most HEARTBEAT_PERIOD before the
    silence, the loss shows at the first read more than HEARTBEAT_TIMEOUT after it, SAFE one
    tick later."""
    fr = _run(law, _silence_drive_1)
    k_fault = fr.first(State.FAULT)
    cause = fr.run.transitions[-2].cause
    assert cause.startswith("drive fault: node 1 (winch_drive) heartbeat lost ("), cause
    k_safe = _check_safe(fr, k_fault, cause)
    print(f"{law}: {cause}")
    _check_heartbeat_loss(fr, 1, k_fault)
    # the drive's PDOs stopped with its heartbeat; the other nodes kept talking
    assert all(fr.healthy)
    # see test_torque_command_stays_non_negative_while_a_drive_is_silent for the torque floor
    _check_on_the_way(fr, k_safe, torque_floor=False)
    check_record(fr.run)


def test_drive_heartbeat_lost_realtime_goes_safe_within_timeout_plus_ticks() -> None:
    """On the wall clock (as on the rig) the same bound holds in controller time: SAFE within
    HEARTBEAT_TIMEOUT + 2 ticks (+ 1 tick of scheduling allowance), not before
    HEARTBEAT_TIMEOUT - HEARTBEAT_PERIOD."""
    law = "hold"
    fr = _run(law, _silence_drive_1, RUN_S, clocking="realtime")
    stale = [t for t in fr.run.transitions if "stale" in t.cause]
    late = fr.run.loop.skipped_cycles + fr.keep["emulated"].late_episodes
    if stale and late:  # a machine too busy for the 200 Hz grid faults, rightly, on stale data
        pytest.skip(
            f"machine too loaded for a realtime run: {fr.run.loop.skipped_cycles} cycles "
            f"skipped, {fr.keep['emulated'].late_episodes} late physics episodes; "
            f"{_describe(fr.run)}"
        )
    k_fault = fr.first(State.FAULT)
    cause = fr.run.transitions[-2].cause
    assert cause.startswith("drive fault: node 1 (winch_drive) heartbeat lost ("), cause
    k_safe = _check_safe(fr, k_fault, cause)
    _check_heartbeat_loss(fr, 1, k_fault)
    latency = fr.t(k_safe) - fr.t(fr.k0)
    low = HB_TIMEOUT_S - HB_PERIOD_S - HB_JITTER_S
    high = HB_TIMEOUT_S + 3 * TICK_S
    print(
        f"realtime {law}: drive 1 silent -> SAFE after {1e3 * latency:.1f} ms "
        f"({k_safe - fr.k0} ticks; bounds {1e3 * low:.0f}..{1e3 * high:.0f} ms); "
        f"overruns {fr.run.loop.overruns}; {cause}"
    )
    assert low <= latency <= high
    _check_on_the_way(fr, k_safe, torque_floor=False)
    check_record(fr.run)


def test_torque_command_stays_non_negative_while_a_drive_is_silent() -> None:
    """Drive 1 silent with the heartbeat consumer's timeout raised, so that the window before
    the loss is detected is deterministic: every commanded torque must stay >= 0 while the
    controller still runs the law."""

    def no_timeout(keep: dict) -> None:
        keep["backend"].heartbeat_timeout_s = math.inf

    fr = _run("hold", _silence_drive_1, RUN_S, setup=no_timeout)
    active = fr.states == int(State.ACTIVE)
    assert active[fr.k0 :].all(), _describe(fr.run)  # the loss is not detected in this run
    tau = fr.torques[active]
    neg = np.nonzero(fr.torques.min(axis=1) < 0.0)[0]
    print(
        f"hold, drive 1 silent, no heartbeat timeout: torque min {tau.min(axis=0)} N m; "
        f"{neg.size} ticks negative, first {neg[0] - fr.k0 if neg.size else None} ticks after"
    )
    assert tau.min() >= 0.0


# --- drive emergency -----------------------------------------------------------------------------

EMCY_CODE = 0x4310  # excess temperature, drive


@pytest.mark.parametrize("law", LAWS)
def test_drive_emergency_goes_safe_within_two_ticks(law: str) -> None:
    fr = _run(law, lambda keep: keep["emulated"].emergency(2, EMCY_CODE))
    k_fault = fr.first(State.FAULT)
    cause = f"drive fault: drive 2 emergency 0x{EMCY_CODE:04X}"
    k_safe = _check_safe(fr, k_fault, cause)
    print(
        f"{law}: drive 2 EMCY -> FAULT after {k_fault - fr.k0} ticks "
        f"(bound {EMCY_FAULT_TICKS_MAX}), SAFE after {k_safe - fr.k0} "
        f"(bound {EMCY_FAULT_TICKS_MAX + 1}); {cause}"
    )
    assert k_fault - fr.k0 <= EMCY_FAULT_TICKS_MAX
    assert (2, EMCY_CODE) in fr.keep["backend"].cache.emcy_events
    assert not fr.drives_ok[k_fault]
    rec = fr.run.record
    after = rec[:, 0] >= fr.run.ticks[k_safe, 0]
    print(
        f"  true tensions after SAFE (drive 2 braked in FAULT): "
        f"{rec[after][:, T_COLS].min(axis=0).round(2)} N (min per cable)"
    )
    _check_on_the_way(fr, k_safe)
    check_record(fr.run)


# --- angle sensor silent / frozen ----------------------------------------------------------------


@pytest.mark.parametrize("law", LAWS)
def test_angle_sensor_silent_holds_within_the_stale_bound(law: str) -> None:
    """No inclinometer TPDO: HOLD once the last sample is older than stale_after_s. The node's
    heartbeat stops too; a lost sensor node only makes its data stale (a lost drive is a
    fault), so the rig stays in HOLD with the cables under tension control."""
    fr = _run(law, lambda keep: keep["emulated"].silence(p.INCLINOMETER_ID))
    k_hold = fr.first(State.HOLD)
    n = k_hold - fr.k0
    hold = next(t for t in fr.run.transitions if t.target == State.HOLD)
    print(
        f"{law}: inclinometer silent -> HOLD after {n} ticks "
        f"(bounds {STALE_TICKS_MIN}..{STALE_TICKS_MAX}); {_describe(fr.run)}"
    )
    assert STALE_TICKS_MIN <= n <= STALE_TICKS_MAX
    assert hold.source == State.ACTIVE
    assert hold.cause.startswith("swing-angle sensor stale (")
    _check_on_the_way(fr, k_hold)
    # and stays there to the end of the run, well past the heartbeat timeout
    assert set(fr.states[k_hold:]) == {int(State.HOLD)}, _describe(fr.run)
    assert fr.run.transitions[-1].target == State.HOLD
    _check_on_the_way(fr, len(fr.states))
    check_record(fr.run)


@pytest.mark.parametrize("law", LAWS)
def test_angle_sensor_frozen_holds_within_freeze_after_s(law: str) -> None:
    """The plant's swing sensor freezes (same value, fresh samples): the inclinometer keeps
    sending it over the bus, and the supervisor sees a frozen value."""
    freeze = {"sensor": "swing_angle", "kind": "freeze", "start_s": FAULT_AT_S, "duration_s": 60}
    fr = _run(law, lambda keep: None, faults=[freeze])
    k_hold = fr.first(State.HOLD)
    n = k_hold - fr.k0
    hold = next(t for t in fr.run.transitions if t.target == State.HOLD)
    print(
        f"{law}: swing freeze -> HOLD after {n} ticks "
        f"(bounds {FREEZE_TICKS_MIN}..{FREEZE_TICKS_MAX}); {hold.cause}"
    )
    assert FREEZE_TICKS_MIN <= n <= FREEZE_TICKS_MAX
    assert hold.source == State.ACTIVE
    assert hold.cause.startswith("swing-angle sensor frozen")
    assert fr.run.transitions[-1] is hold
    assert set(fr.states[k_hold:]) == {int(State.HOLD)}
    assert fr.keep["backend"].cache.implausible == 0
    _check_on_the_way(fr, k_hold)
    check_record(fr.run)


# --- malformed and foreign frames ----------------------------------------------------------------


def _foreign_frames(keep: dict) -> None:
    """From another node (a second virtual bus on the controller's channel)."""
    channel = keep["backend"]._bus.channel_id
    frames = [
        (p.INCLINOMETER_TPDO.cob_id, b"\x01\x02\x03"),  # 3 bytes, the TPDO has 8: malformed
        (p.HEARTBEAT_BASE + 1, b"\x05\x00"),  # 2-byte heartbeat: malformed
        (p.INCLINOMETER_TPDO.cob_id, struct.pack("<ii", 95_000, 0)),  # 95 deg: implausible
        (0x123, b"\xde\xad"),  # nobody's COB-ID: unknown
    ]
    with can.Bus(interface="virtual", channel=channel) as bus:
        for cob_id, data in frames:
            bus.send(can.Message(arbitration_id=cob_id, data=data, is_extended_id=False))


def test_malformed_and_unknown_frames_are_counted_and_the_law_stays_active() -> None:
    fr = _run("hold", _foreign_frames)
    cache = fr.keep["backend"].cache
    print(
        f"hold: foreign frames -> malformed {cache.malformed}, implausible "
        f"{cache.implausible}, unknown {cache.unknown}, callback errors "
        f"{cache.callback_errors}; {_describe(fr.run)}"
    )
    assert (cache.malformed, cache.implausible, cache.unknown) == (2, 1, 1)
    assert cache.callback_errors == 0
    assert all(fr.healthy) and fr.keep["backend"].network is None  # closed after the run
    assert [t.target for t in fr.run.transitions] == [State.PRETENSION, State.ACTIVE]
    assert set(fr.states[fr.k0 :]) == {int(State.ACTIVE)}
    assert all(fr.drives_ok[fr.k0 :])
    assert set(fr.write_status) == {Status.OK}
    _check_on_the_way(fr, len(fr.run.ticks) - 1)
    check_record(fr.run)


# --- the bus gone --------------------------------------------------------------------------------


@pytest.mark.parametrize("law", LAWS)
def test_bus_quiet_goes_safe_on_stale_load_cells(law: str) -> None:
    """Nothing on the bus any more: the load cells go stale first (a hard fault), long before
    any heartbeat is missed."""
    fr = _run(law, lambda keep: keep["emulated"].bus_quiet())
    k_fault = fr.first(State.FAULT)
    cause = fr.run.transitions[-2].cause
    assert cause.startswith("load cells stale ("), cause
    k_safe = _check_safe(fr, k_fault, cause)
    n = k_fault - fr.k0
    print(
        f"{law}: bus quiet -> FAULT after {n} ticks (bounds {STALE_TICKS_MIN}.."
        f"{STALE_TICKS_MAX}), SAFE after {k_safe - fr.k0}; {cause}"
    )
    assert STALE_TICKS_MIN <= n <= STALE_TICKS_MAX
    assert fr.keep["emulated"].stats()["frames_dropped"] > 0
    _check_on_the_way(fr, k_safe)
    check_record(fr.run)


@pytest.mark.parametrize("law", LAWS)
def test_python_can_error_goes_safe_with_a_bus_error(law: str) -> None:
    """The controller's bus raises on send (as python-can does on bus-off): that write
    returns ERROR, the next read reports the drives not ok, FAULT, then SAFE."""

    def bus_off(keep: dict) -> None:
        def send(msg, timeout=None):
            raise can.CanOperationError("bus-off (test)")

        keep["backend"]._bus.send = send

    fr = _run(law, bus_off)
    k_fault = fr.first(State.FAULT)
    cause = "drive fault: bus error: bus-off (test)"
    k_safe = _check_safe(fr, k_fault, cause)
    print(f"{law}: bus error -> FAULT after {k_fault - fr.k0} ticks (1), SAFE after 2; {cause}")
    assert k_fault - fr.k0 == 1
    assert set(fr.write_status[: fr.k0]) == {Status.OK}
    assert set(fr.write_status[fr.k0 :]) == {Status.ERROR}
    assert all(fr.drives_ok[: fr.k0 + 1])
    assert not any(fr.drives_ok[fr.k0 + 1 :])
    assert {f.split(":")[0] for f in fr.drive_fault[fr.k0 + 1 :]} == {"bus error"}
    backend = fr.keep["backend"]
    assert backend.send_errors == len(fr.run.ticks) - fr.k0
    assert backend.write_errors == backend.send_errors
    _check_on_the_way(fr, k_safe)
    check_record(fr.run)


# --- bus supervision -----------------------------------------------------------------------------


def _stop_drive_3(keep: dict) -> None:
    """Drive 3 goes to NMT STOPPED as if commanded (not on the bus: that would be a foreign NMT
    frame, see the next test)."""
    keep["emulated"].nodes[3]._on_nmt(0, bytearray([0x02, 3]), 0.0)


def test_drive_leaving_nmt_operational_goes_safe_naming_the_node() -> None:
    """Its next heartbeat (within one period of simulated time, decoded before the next tick)
    says STOPPED: a drive fault."""
    fr = _run("hold", _stop_drive_3)
    k_fault = fr.first(State.FAULT)
    cause = fr.run.transitions[-2].cause
    print(f"hold: drive 3 stopped -> FAULT after {k_fault - fr.k0} ticks; {cause}")
    assert cause == "drive fault: node 3 (winch_drive) left NMT Operational (stopped)", cause
    assert k_fault - fr.k0 <= math.ceil(HB_PERIOD_S * RATE_HZ) + 1
    k_safe = _check_safe(fr, k_fault, cause)
    _check_on_the_way(fr, k_safe, torque_floor=False)
    check_record(fr.run)


def _second_master(keep: dict) -> None:
    """Another node sends an RPDO to drive 2 (a second virtual bus on the controller's channel)."""
    channel = keep["backend"]._bus.channel_id
    lay = p.drive_rpdo1(2)
    with can.Bus(interface="virtual", channel=channel) as bus:
        data = lay.codec.pack(p.CW_ENABLE_OPERATION, 0, 0)
        bus.send(can.Message(arbitration_id=lay.cob_id, data=data, is_extended_id=False))


def test_another_master_on_the_bus_goes_safe() -> None:
    fr = _run("hold", _second_master)
    k_fault = fr.first(State.FAULT)
    cause = fr.run.transitions[-2].cause
    print(f"hold: foreign RPDO -> FAULT after {k_fault - fr.k0} ticks; {cause}")
    assert cause.startswith("drive fault: another master on the bus (frame on 0x202"), cause
    assert k_fault - fr.k0 <= 1
    assert fr.keep["backend"].cache.foreign_frames == 1
    k_safe = _check_safe(fr, k_fault, cause)
    _check_on_the_way(fr, k_safe)
    check_record(fr.run)


def test_extended_frame_on_a_tpdo_id_is_not_decoded() -> None:
    """A 29-bit frame whose id is the inclinometer's TPDO (95 deg) is counted, not decoded."""

    def extended(keep: dict) -> None:
        channel = keep["backend"]._bus.channel_id
        data = struct.pack("<ii", 95_000, 0)
        with can.Bus(interface="virtual", channel=channel) as bus:
            bus.send(can.Message(arbitration_id=p.INCLINOMETER_TPDO.cob_id, data=data))

    fr = _run("hold", extended)
    cache = fr.keep["backend"].cache
    assert (cache.extended_frames, cache.implausible, cache.malformed) == (1, 0, 0)
    assert [t.target for t in fr.run.transitions] == [State.PRETENSION, State.ACTIVE]
    _check_on_the_way(fr, len(fr.run.ticks) - 1)
