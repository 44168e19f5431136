"""The rig interface every backend implements (template method, as python-can's ``BusABC``).

Lifecycle, as ros2_control's hardware interface: ``configure()`` does the slow work,
``activate()`` enables the drives, the cyclic ``read()``/``write()`` never block and return a
:class:`~hal.types.Status` instead of raising, ``deactivate()`` disables the drives. The public
``read``/``write`` count calls and failures once for all backends; a backend fills in only
``_read_internal``/``_write_internal``.
"""

from __future__ import annotations

import abc

from hal.types import DriveCommand, SensorSnapshot, Status


class RigInterface(abc.ABC):
    """Sensors in, drive commands out."""

    def __init__(self) -> None:
        self.read_errors = 0
        self.write_errors = 0
        self.ticks = 0

    def configure(self) -> None:  # noqa: B027 - optional hook
        """Slow set-up (open the bus, map PDOs, ...). Raises HalConfigurationError."""

    def activate(self, fault_reset: bool = False) -> None:  # noqa: B027 - optional hook
        """Enable the drives. Raises HalActivationError. A drive found in fault is reset only
        when *fault_reset* is set (an operator's reset allowed it); otherwise it is an error."""

    def deactivate(self) -> None:  # noqa: B027 - optional hook
        """Disable the drives (after the controller has brought the rig to rest)."""

    def healthy(self) -> bool:
        """Whether the backend's receive machinery is alive (threads, bus)."""
        return True

    def health(self) -> dict:
        """What an operator wants to see of the backend (for the status document): plain JSON
        data, read without locking from any thread; empty by default."""
        return {}

    def read(self, now_s: float, snapshot: SensorSnapshot) -> Status:
        """Fill *snapshot* with the newest values at controller time *now_s*; never blocks."""
        self.ticks += 1
        try:
            status = self._read_internal(now_s, snapshot)
        except Exception:  # a backend bug must reach the supervisor, not kill the loop
            status = Status.ERROR
        if status is not Status.OK:
            self.read_errors += 1
        return status

    def write(self, now_s: float, command: DriveCommand) -> Status:
        """Send *command* to the drives; never blocks."""
        try:
            status = self._write_internal(now_s, command)
        except Exception:
            status = Status.ERROR
        if status is not Status.OK:
            self.write_errors += 1
        return status

    @abc.abstractmethod
    def _read_internal(self, now_s: float, snapshot: SensorSnapshot) -> Status: ...

    @abc.abstractmethod
    def _write_internal(self, now_s: float, command: DriveCommand) -> Status: ...
