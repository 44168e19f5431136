"""The heartbeat clocks (hal/canopen/heartbeat_clock.py): the stepped clock of lockstep runs
sends a periodic frame at its start and then once per period of simulated time, from the
thread that advances it; the wall clock sends from python-can's thread."""

from __future__ import annotations

import uuid

import can
import pytest

from hal.canopen.heartbeat_clock import WALL_CLOCK, SteppedClock

HB_ID = 0x77F
PERIOD_S = 0.1


class RecordingBus:
    """Records what is sent; raises *fail* times first when told to."""

    def __init__(self, fail: int = 0) -> None:
        self.sent: list[tuple[int, bytes]] = []
        self.fail = fail

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self.fail:
            self.fail -= 1
            raise can.CanOperationError("bus-off (test)")
        self.sent.append((msg.arbitration_id, bytes(msg.data)))


def test_stepped_frames_go_out_at_the_start_and_once_per_simulated_period() -> None:
    clock = SteppedClock()
    bus = RecordingBus()
    task = clock.start_periodic(bus, HB_ID, [0x05], PERIOD_S)  # type: ignore[arg-type]
    assert bus.sent == [(HB_ID, b"\x05")]  # at once, as python-can's task
    sent_at = []
    for k in range(1, 101):  # 0.5 s in 5 ms steps
        clock.advance_to(k * 0.005)
        if len(bus.sent) > len(sent_at) + 1:
            sent_at.append(round(clock.now(), 6))
    assert sent_at == [0.1, 0.2, 0.3, 0.4, 0.5]
    assert task.alive and clock.tasks == 1


def test_a_jump_over_several_periods_sends_one_frame_with_the_latest_data() -> None:
    clock = SteppedClock(start_s=2.0)
    bus = RecordingBus()
    task = clock.start_periodic(bus, HB_ID, [0x7F], PERIOD_S)  # type: ignore[arg-type]
    task.update([0x05])
    clock.advance_to(2.55)
    assert bus.sent == [(HB_ID, b"\x7f"), (HB_ID, b"\x05")]
    clock.advance_to(2.59)  # the next is due at 2.6
    assert len(bus.sent) == 2
    clock.advance_to(2.6)
    assert len(bus.sent) == 3


def test_a_stopped_task_sends_nothing_and_leaves_the_clock() -> None:
    clock = SteppedClock()
    bus = RecordingBus()
    task = clock.start_periodic(bus, HB_ID, [0x05], PERIOD_S)  # type: ignore[arg-type]
    task.stop()
    clock.advance_to(1.0)
    assert len(bus.sent) == 1
    assert not task.alive and clock.tasks == 0


def test_send_errors_follow_python_cans_on_error_rule() -> None:
    """on_error returning True keeps the task; no on_error stops it at the first error."""
    clock = SteppedClock()
    errors: list[Exception] = []
    kept = clock.start_periodic(
        RecordingBus(fail=2),  # type: ignore[arg-type]
        HB_ID,
        [0x05],
        PERIOD_S,
        on_error=lambda exc: errors.append(exc) is None,
    )
    stopped = clock.start_periodic(RecordingBus(fail=1), HB_ID, [0x05], PERIOD_S)  # type: ignore[arg-type]
    clock.advance_to(0.3)
    assert len(errors) == 2 and kept.alive
    assert not stopped.alive and clock.tasks == 1


def test_the_stepped_clock_refuses_to_run_backwards() -> None:
    clock = SteppedClock(start_s=1.0)
    with pytest.raises(ValueError, match="runs forward"):
        clock.advance_to(0.5)


def test_the_wall_clock_sends_from_a_thread_until_stopped() -> None:
    channel = f"ppcdm-test-{uuid.uuid4().hex}"
    with (
        can.Bus(interface="virtual", channel=channel) as tx,
        can.Bus(interface="virtual", channel=channel) as rx,
    ):
        task = WALL_CLOCK.start_periodic(tx, HB_ID, [0x05], PERIOD_S)
        try:
            msg = rx.recv(timeout=5.0)
            assert msg is not None and msg.arbitration_id == HB_ID and bytes(msg.data) == b"\x05"
            assert task.alive
        finally:
            task.stop()
        assert not task.alive
