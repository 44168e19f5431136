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

from ppcdm_ctrl.model.safe_yaml import (
    FileRefusedError,
    YamlRefusedError,
    clip,
    parse,
    read_bytes,
    short,
)

M = TypeVar("M", bound=pydantic.BaseModel)
MAX_PROBLEMS = 50  # lines of one file's report; a file can hold up to MAX_NODES bad values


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
    """Read one YAML mapping from *path*, with every cost bounded (see ``safe_yaml``).

    :raises ConfigError: missing/unreadable file, not a regular file, too big, not UTF-8, YAML
        syntax error, a key repeated in a mapping, too deep or (with aliases) too many values,
        or a top level that is not a mapping.
    """
    p = Path(path)
    try:
        raw = read_bytes(p)
    except FileRefusedError as exc:
        raise ConfigError(p, [str(exc)]) from None
    except (FileNotFoundError, NotADirectoryError):
        raise ConfigError(p, ["file not found"]) from None
    except OSError as exc:
        raise ConfigError(p, [f"cannot read file: {exc.strerror or exc}"]) from None
    except ValueError:  # os.stat: "embedded null byte"
        raise ConfigError(p, ["cannot read file: the path contains a NUL character"]) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(p, [f"not UTF-8 text (byte {exc.start}): is this a YAML file?"]) from None
    try:
        data = parse(text)
    except yaml.YAMLError as exc:
        raise ConfigError(p, [_yaml_problem(exc)]) from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(p, [f"top level must be a mapping of keys, got {type(data).__name__}"])
    return data


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """One line for a YAML error: where, and what (PyYAML's or libyaml's words, clipped)."""
    mark = getattr(exc, "problem_mark", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
    problem = clip(str(getattr(exc, "problem", None) or exc), 200)
    if isinstance(exc, YamlRefusedError):
        return f"{where}{problem}"
    return f"YAML syntax error: {where}{problem}"


def _walk(model: type[pydantic.BaseModel], loc: tuple[Any, ...]):
    """Follow *loc* through nested models; drop the tags pydantic inserts for tagged unions.

    Returns the path as the user wrote it and the model that holds its last key (or None).
    """
    path: list[Any] = []
    current: Any = model
    items = list(loc)
    i = 0
    while i < len(items):
        item = items[i]
        path.append(item)
        i += 1
        if isinstance(item, int) or current is None:
            continue
        fields = getattr(current, "model_fields", None)
        if not fields or item not in fields:
            current = None
            continue
        members = _models_in(fields[item].annotation)
        if len(members) > 1 and i < len(items) and isinstance(items[i], str):
            tag = items[i]
            chosen = [m for m in members if _tag_of(m) == tag]
            if chosen:  # the next loc item is a union tag, not a key of the file
                i += 1
                current = chosen[0]
                continue
        current = members[0] if len(members) == 1 else None
    return path, current


def _models_in(annotation: Any) -> list[type[pydantic.BaseModel]]:
    if isinstance(annotation, type) and issubclass(annotation, pydantic.BaseModel):
        return [annotation]
    found: list[type[pydantic.BaseModel]] = []
    for arg in getattr(annotation, "__args__", ()) or ():
        found.extend(_models_in(arg))
    return found


def _tag_of(model: type[pydantic.BaseModel]) -> str | None:
    field = model.model_fields.get("model")
    return field.default if field is not None and isinstance(field.default, str) else None


def _key_path(path: list[Any]) -> str:
    parts: list[str] = []
    for item in path:
        if isinstance(item, int):
            parts.append(f"[{item}]")
        else:
            parts.append(("." if parts else "") + clip(str(item), 40))
    return "".join(parts) or "(top level)"


def describe_errors(model: type[pydantic.BaseModel], exc: pydantic.ValidationError) -> list[str]:
    """Turn pydantic's errors into one line each: key path, value, and what is allowed."""
    lines = []
    errors = exc.errors()
    for err in errors[:MAX_PROBLEMS]:
        loc = tuple(err.get("loc", ()))
        path, _ = _walk(model, loc)
        key = _key_path(path)
        kind = err.get("type", "")
        value = err.get("input")
        msg = err.get("msg", "invalid value")
        if kind == "extra_forbidden":
            _, parent = _walk(model, loc[:-1])
            allowed = sorted(getattr(parent, "model_fields", {}) or {})
            hint = f"; allowed keys here: {', '.join(allowed)}" if allowed else ""
            lines.append(f"{key}: unknown key{hint}")
        elif kind == "missing":
            lines.append(f"{key}: required key is missing")
        elif kind in ("union_tag_invalid", "union_tag_not_found"):
            tags = err.get("ctx", {}).get("expected_tags", "")
            tag_key = _key_path([*path, "model"])
            lines.append(
                f"{tag_key}: value {short(err.get('ctx', {}).get('tag'))} is not allowed: "
                f"use one of {tags}"
            )
        elif kind == "value_error":  # a model's own rule: its message names keys and values
            text = clip(msg.removeprefix("Value error, "), 300)
            lines.append(text if not loc else f"{key}: {text}")
        else:
            lines.append(f"{key}: value {short(value)} is not allowed: {clip(msg, 200)}")
    if len(errors) > MAX_PROBLEMS:
        lines.append(f"... and {len(errors) - MAX_PROBLEMS} more problems")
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
