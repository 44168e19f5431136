"""One exception tree for the HAL (as python-can's ``can.exceptions``).

Only the slow lifecycle calls raise; the cyclic ``read``/``write`` return a :class:`Status`.
"""


class HalError(Exception):
    """Base of every HAL error."""


class HalConfigurationError(HalError):
    """The backend cannot be configured (bad config, device missing, object not PDO-mapped)."""


class HalActivationError(HalError):
    """The drives could not be enabled (state machine stuck, fault not resettable)."""


class HalBackendNotFoundError(HalConfigurationError):
    """No backend of that name is registered."""
