"""Names of the control laws the controller offers (``--controller``), kept import-light."""

LAW_NAMES: tuple[str, ...] = ("acat", "hold")
