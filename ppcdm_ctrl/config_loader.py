"""Load YAML files into frozen, validated pydantic models, with errors a rig engineer can act on.

Every failure (missing file, YAML syntax, unknown key, wrong type, value out of range) becomes a
:class:`ConfigError` whose message names the file, the key's path, the offending value and what
is allowed. The CLI prints that message and exits non-zero; no traceback reaches the user.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeVar

import pydantic
import yaml

M = TypeVar("M", bound=pydantic.BaseModel)


class ConfigError(Exception):
    """A configuration file could not be read or failed validation.

    :param path: the file concerned.
    :param problems: one human-readable line per problem.
    """

    def __init__(self, path: str | Path, problems: list[str]) -> None:
        self.path = str(path)
        self.problems = problems
        super().__init__("\n".join(f"{self.path}: {p}" for p in problems))


def read_yaml(path: str | Path) -> dict[str, Any]:
    """Read one YAML mapping from *path*.

    :raises ConfigError: missing/unreadable file, YAML syntax error, or a top level that is not
        a mapping.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(p, ["file not found"]) from None
    except OSError as exc:
        raise ConfigError(p, [f"cannot read file: {exc.strerror}"]) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError(p, [f"YAML syntax error: {where}{problem}"]) from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(p, [f"top level must be a mapping of keys, got {type(data).__name__}"])
    return data


def _key_path(loc: tuple[Any, ...]) -> str:
    parts: list[str] = []
    for item in loc:
        if isinstance(item, int):
            parts.append(f"[{item}]")
        else:
            parts.append(("." if parts else "") + str(item))
    return "".join(parts) or "(top level)"


def _allowed_keys(model: type[pydantic.BaseModel], loc: tuple[Any, ...]) -> list[str]:
    """Walk *loc* (minus its last item) through nested models to list the keys allowed there."""
    current: Any = model
    for item in loc[:-1]:
        if isinstance(item, int):
            continue
        fields = getattr(current, "model_fields", None)
        if not fields or item not in fields:
            return []
        current = _inner_model(fields[item].annotation)
        if current is None:
            return []
    fields = getattr(current, "model_fields", None)
    return sorted(fields) if fields else []


def _inner_model(annotation: Any) -> type[pydantic.BaseModel] | None:
    if isinstance(annotation, type) and issubclass(annotation, pydantic.BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()) or ():
        found = _inner_model(arg)
        if found is not None:
            return found
    return None


def describe_errors(model: type[pydantic.BaseModel], exc: pydantic.ValidationError) -> list[str]:
    """Turn pydantic's errors into one line each: key path, value, and what is allowed."""
    lines = []
    for err in exc.errors():
        loc = tuple(err.get("loc", ()))
        key = _key_path(loc)
        kind = err.get("type", "")
        value = err.get("input")
        if kind == "extra_forbidden":
            allowed = _allowed_keys(model, loc)
            hint = f"; allowed keys here: {', '.join(allowed)}" if allowed else ""
            lines.append(f"{key}: unknown key{hint}")
        elif kind == "missing":
            lines.append(f"{key}: required key is missing")
        else:
            msg = err.get("msg", "invalid value")
            lines.append(f"{key}: value {value!r} is not allowed: {msg}")
    return lines


def load_model(model: type[M], path: str | Path, data: dict[str, Any] | None = None) -> M:
    """Validate the YAML at *path* (or already-read *data*) into *model*.

    :raises ConfigError: with every problem found, each naming file, key path and value.
    """
    if data is None:
        data = read_yaml(path)
    try:
        return model.model_validate(data)
    except pydantic.ValidationError as exc:
        raise ConfigError(path, describe_errors(model, exc)) from None
