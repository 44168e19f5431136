"""The table of anti-swing laws by name (see the package docstring)."""

from __future__ import annotations

from importlib import import_module

from ppcdm_ctrl.control.laws.base import Law
from ppcdm_ctrl.model.params import LAW_NAMES

LAWS: dict[str, Law] = {
    name: import_module(f"ppcdm_ctrl.control.laws.{name}").LAW for name in LAW_NAMES
}


def law_by_name(name: str) -> Law:
    """The law called *name*.

    :raises ValueError: naming the key, the value and the names allowed.
    """
    try:
        return LAWS[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"controller.law: value {name!r} is not allowed: use one of {', '.join(LAWS)}"
        ) from None
