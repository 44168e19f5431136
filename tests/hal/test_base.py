"""The template methods of the rig interface (hal/base.py): the cyclic read/write count calls and
failures for every backend and turn a backend's exception into Status.ERROR."""

from __future__ import annotations

import pytest

from hal.base import RigInterface
from hal.types import DriveCommand, DriveMode, SensorSnapshot, Status


class FakeBackend(RigInterface):
    """Scripted results: each call pops the next Status, or raises it if it is an exception."""

    def __init__(self, reads=(), writes=()) -> None:
        super().__init__()
        self.reads = list(reads)
        self.writes = list(writes)
        self.read_calls: list[float] = []
        self.write_calls: list[float] = []

    @staticmethod
    def _next(script):
        item = script.pop(0) if script else Status.OK
        if isinstance(item, BaseException):
            raise item
        return item

    def _read_internal(self, now_s: float, snapshot: SensorSnapshot) -> Status:
        self.read_calls.append(now_s)
        snapshot.swing_t_s = now_s
        return self._next(self.reads)

    def _write_internal(self, now_s: float, command: DriveCommand) -> Status:
        self.write_calls.append(now_s)
        return self._next(self.writes)


def test_the_interface_is_abstract() -> None:
    with pytest.raises(TypeError):
        RigInterface()  # type: ignore[abstract]

    class ReadOnly(RigInterface):
        def _read_internal(self, now_s, snapshot):
            return Status.OK

    with pytest.raises(TypeError):
        ReadOnly()  # type: ignore[abstract]


def test_fresh_backend_counters_and_default_hooks() -> None:
    b = FakeBackend()
    assert (b.ticks, b.read_errors, b.write_errors) == (0, 0, 0)
    assert b.configure() is None
    assert b.activate() is None
    assert b.deactivate() is None
    assert b.healthy() is True


def test_read_ok_counts_a_tick_and_fills_the_snapshot() -> None:
    b = FakeBackend()
    snap = SensorSnapshot()
    for k in range(3):
        assert b.read(0.005 * k, snap) is Status.OK
    assert b.ticks == 3
    assert b.read_errors == 0
    assert b.read_calls == [0.0, 0.005, 0.01]
    assert snap.swing_t_s == 0.01


@pytest.mark.parametrize(
    "failure",
    [RuntimeError("bus gone"), ValueError("bad frame"), ZeroDivisionError(), KeyError("x")],
    ids=lambda e: type(e).__name__,
)
def test_read_turns_a_backend_exception_into_error(failure: Exception) -> None:
    b = FakeBackend(reads=[Status.OK, failure, Status.OK])
    snap = SensorSnapshot()
    results = [b.read(t, snap) for t in (0.0, 0.005, 0.01)]
    assert results == [Status.OK, Status.ERROR, Status.OK]
    assert b.ticks == 3  # the failed call is a tick too
    assert b.read_errors == 1
    assert b.write_errors == 0


def test_read_counts_an_error_status() -> None:
    b = FakeBackend(reads=[Status.ERROR, Status.ERROR, Status.OK])
    snap = SensorSnapshot()
    assert [b.read(0.0, snap) for _ in range(3)] == [Status.ERROR, Status.ERROR, Status.OK]
    assert (b.ticks, b.read_errors) == (3, 2)


@pytest.mark.parametrize(
    "failure", [RuntimeError("drive offline"), OSError("ENOBUFS")], ids=lambda e: type(e).__name__
)
def test_write_turns_a_backend_exception_into_error(failure: Exception) -> None:
    b = FakeBackend(writes=[failure, Status.ERROR, Status.OK])
    cmd = DriveCommand(enable=True, mode=DriveMode.TORQUE)
    assert [b.write(t, cmd) for t in (0.0, 0.005, 0.01)] == [
        Status.ERROR,
        Status.ERROR,
        Status.OK,
    ]
    assert b.write_errors == 2
    assert b.read_errors == 0
    assert b.ticks == 0  # ticks count reads (one per cycle), not writes
    assert b.write_calls == [0.0, 0.005, 0.01]


@pytest.mark.parametrize("exc", [KeyboardInterrupt, SystemExit])
def test_operator_interrupts_are_not_swallowed(exc: type[BaseException]) -> None:
    b = FakeBackend(reads=[exc()], writes=[exc()])
    with pytest.raises(exc):
        b.read(0.0, SensorSnapshot())
    with pytest.raises(exc):
        b.write(0.0, DriveCommand())


def test_the_direct_plant_backend_reads_and_writes_through_the_template() -> None:
    from ppcdm_ctrl.model.params import Rig
    from sim_plant.backend import DirectPlantBackend
    from sim_plant.scenario import Scenario

    scenario = Scenario.model_validate({"name": "t", "duration_s": 0.1})
    b = DirectPlantBackend(Rig(), scenario)
    b.configure()
    b.activate()
    snap = SensorSnapshot()
    assert b.read(0.02, snap) is Status.OK
    assert b.ticks == 1
    assert snap.drives_ok is True
    assert 0.0 < snap.load_t_s <= 0.02
    # a backend bug (here: a command with a malformed torque list) becomes a counted error
    bad = DriveCommand(enable=True, mode=DriveMode.TORQUE, torque_n_m=[1.0, 2.0])
    assert b.write(0.02, bad) is Status.ERROR
    assert b.write_errors == 1
    assert b.write(0.02, DriveCommand()) is Status.OK
    assert b.write_errors == 1
