"""Which config changes a running daemon may take on a reload (SIGHUP), and which need a restart.

Reloadable is the controller's *tuning*: estimator noise, the laws' gains (``acat``, ``hold``),
the tension loop's gains and feed-forward switches, the tension assist's goal and gain, and the
pretension and engage ramps. Everything else needs a restart:

* every key outside ``controller``: crane geometry, the crane's place on the ship, payload,
  cables, the winches and drives (torque and speed limits, the drive's own speed loop), the
  sensors, the HAL (bus, timeouts), the daemon's set-up and the plant; the running objects
  were built from them at start;
* the supervisor's safety limits, ``controller.limits.*`` (tension bounds, overload and slack
  margins, staleness, swing and cable-speed limits) and the slew limit of every target tension
  (``controller.max_tension_rate_n_s``): a reload must never be a way to loosen a limit under
  a load, and the limit a fault was judged by stays the one the run started with;
* modes: the loop rate, the anti-swing law, the tension loop's drive mode (torque or velocity:
  the drives run cyclic synchronous torque or velocity, chosen at enable), the assist on/off;
* the safe stop's ramp (``controller.stop_ramp_s``), part of how the run ends.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any

from ppcdm_ctrl.model.params import Rig

#: Key paths under ``controller`` (a path or the section it starts) that need a restart, and why.
RESTART_ONLY: dict[str, str] = {
    "controller.rate_hz": "the loop's rate",
    "controller.law": "the anti-swing law",
    "controller.limits": "a safety limit of the supervisor",
    "controller.max_tension_rate_n_s": "a safety limit (the slew of every target tension)",
    "controller.mpc.max_tension_rate_n_s": "a safety limit (the slew of every target tension)",
    "controller.stop_ramp_s": "the safe stop's ramp",
    "controller.tension_loop.mode": "the drives' mode (cyclic synchronous torque or velocity)",
    "controller.assist.enabled": "a mode (tension assist on or off)",
}
#: Why each top-level section outside ``controller`` needs a restart.
SECTION_REASONS: dict[str, str] = {
    "crane": "the crane geometry",
    "ship": "the crane's place on the ship (the controller's lever)",
    "payload": "the payload",
    "cable": "the cables",
    "winch": "a winch or drive setting",
    "sensors": "a sensor setting",
    "hal": "the HAL (bus, backend, timeouts)",
    "daemon": "the daemon's set-up",
    "plant": "the emulated plant",
}


def changed_keys(old: Mapping[str, Any], new: Mapping[str, Any], prefix: str = "") -> Iterator[str]:
    """The dotted key paths whose values differ, leaves first found in *old*'s key order."""
    for key in [*old, *(k for k in new if k not in old)]:
        a, b = old.get(key), new.get(key)
        if a == b:
            continue
        path = f"{prefix}{key}"
        if isinstance(a, Mapping) and isinstance(b, Mapping):
            yield from changed_keys(a, b, f"{path}.")
        else:
            yield path


def restart_reason(path: str) -> str:
    """Why a change of the key *path* needs a restart, or '' if it is reloadable tuning."""
    top = path.split(".", 1)[0]
    if top != "controller":
        what = SECTION_REASONS.get(top, "not the controller's tuning")
        return f"{what}: only the controller's tuning can be reloaded"
    for key, what in RESTART_ONLY.items():
        if path == key or path.startswith(f"{key}."):
            return f"{what}: cannot change while running"
    return ""


def reload_problem(old: Rig, new: Rig) -> str:
    """'' when *new* differs from *old* only in reloadable tuning; else the first key path (in
    the schema's order) that needs a restart, and why."""
    for path in changed_keys(old.model_dump(), new.model_dump()):
        reason = restart_reason(path)
        if reason:
            return f"{path}: {reason}; restart for this change"
    return ""
