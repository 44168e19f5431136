"""Config overlays: a few keys changed on top of a base rig file.

A tuning sweep ends in one (``kind: overlay``), and the sweep itself names its parameters by
dotted key paths (``controller.hold.stiffness_n_m``). An overlay file reads::

    kind: overlay
    base: rig.yaml            # relative to the overlay file
    set:
      controller:
        hold: {stiffness_n_m: 900.0}

``load_rig`` accepts an overlay wherever it accepts a rig file: the merged mapping is validated
as a whole, so a key that does not exist or a value out of range is reported like in a rig file.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ppcdm_ctrl.model.config_loader import ConfigError, read_yaml
from ppcdm_ctrl.model.safe_yaml import clip, short

MAX_DEPTH = 8  # overlays on overlays: deeper than this is a loop or a mistake
OVERLAY_KEYS = {"kind", "base", "set", "comment"}


def nest(flat: Mapping[str, Any]) -> dict[str, Any]:
    """``{"a.b": 1, "a.c": 2}`` -> ``{"a": {"b": 1, "c": 2}}``."""
    out: dict[str, Any] = {}
    for dotted, value in flat.items():
        keys = dotted.split(".")
        node = out
        for key in keys[:-1]:
            node = node.setdefault(key, {})
            if not isinstance(node, dict):
                raise ValueError(f"{dotted}: {key} is both a value and a section")
        node[keys[-1]] = value
    return out


def deep_merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """A copy of *base* with *over* merged in: mappings key by key, anything else replaced."""
    out = copy.deepcopy(dict(base))
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def set_paths(data: Mapping[str, Any], flat: Mapping[str, Any], where: str) -> dict[str, Any]:
    """A copy of *data* with each dotted key of *flat* set; *where* names the source in errors.

    A key path may add a leaf (an optional key left at its default) but must run through
    sections that are mappings; the result still needs validating by its model.

    :raises ConfigError: a path through a value that is not a section.
    """
    out = copy.deepcopy(dict(data))
    for dotted, value in flat.items():
        keys = dotted.split(".")
        node: Any = out
        for i, key in enumerate(keys[:-1]):
            nxt = node.get(key)
            if nxt is None:
                nxt = node[key] = {}
            if not isinstance(nxt, dict):
                at = ".".join(keys[: i + 1])
                raise ConfigError(
                    where, [f"{clip(dotted)}: {clip(at)} is a value ({short(nxt)}), not a section"]
                )
            node = nxt
        node[keys[-1]] = copy.deepcopy(value)
    return out


def resolve_overlay(path: str | Path, data: Mapping[str, Any], depth: int = 0) -> dict[str, Any]:
    """The rig mapping an overlay file stands for: its base (read recursively) with ``set`` merged.

    :raises ConfigError: unknown overlay keys, a missing or unreadable base, a loop of bases.
    """
    path = Path(path)
    extra = sorted(set(data) - OVERLAY_KEYS, key=str)
    if extra:
        raise ConfigError(
            path,
            [
                f"{clip(str(k))}: unknown key; an overlay has {', '.join(sorted(OVERLAY_KEYS))}"
                for k in extra
            ],
        )
    if "base" not in data or not isinstance(data["base"], str) or "\0" in data["base"]:
        raise ConfigError(path, ["base: required: the rig file this overlay changes (a path)"])
    changes = data.get("set") or {}
    if not isinstance(changes, dict):
        raise ConfigError(path, [f"set: must be a mapping of keys, got {type(changes).__name__}"])
    if depth >= MAX_DEPTH:
        raise ConfigError(path, [f"base: more than {MAX_DEPTH} overlays deep (a loop?)"])
    base_path = (path.parent / data["base"]).resolve()
    base = read_yaml(base_path)
    kind = base.get("kind", "rig")
    if kind == "overlay":
        base = resolve_overlay(base_path, base, depth + 1)
    elif kind != "rig":
        raise ConfigError(
            path,
            [f"base: {clip(str(base_path), 200)} is a {short(kind)} file, not a rig or overlay"],
        )
    return deep_merge(base, changes)


def write_overlay(
    path: str | Path, base: str | Path, flat: Mapping[str, Any], comment: str
) -> None:
    """Write an overlay file setting the dotted keys of *flat* on *base* (path made relative)."""
    import os

    import yaml

    path = Path(path)
    rel = os.path.relpath(Path(base).resolve(), path.resolve().parent)
    doc = {"kind": "overlay", "base": rel, "set": nest(flat)}
    text = "".join(f"# {line}\n" for line in comment.splitlines())
    text += yaml.safe_dump(doc, sort_keys=False)
    path.write_text(text, encoding="utf-8")
