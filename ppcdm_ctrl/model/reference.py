"""The configuration reference (``docs/config-reference.md``), generated from the pydantic
models, so that it says what the code validates: every key with its type, default, unit, allowed
range and description, one table per section, each under its model's docstring.

    python -m ppcdm_ctrl.model.reference docs/config-reference.md   # write it
    python -m ppcdm_ctrl.model.reference --check docs/config-reference.md   # exit 1 if stale

Units are the project's convention, the key's name suffix (``_m``, ``_n_s_m``, ``_deg_s``, ...,
longest match first); :data:`UNIT_OVERRIDES` names the few keys whose suffix reads otherwise.
Defaults are the defaults in force: a nested section's keys show the values its parent's
default gives them (``sensors.swing_angle.noise_std`` is 0.05, not the base class's 0).
"""

from __future__ import annotations

import argparse
import inspect
import sys
import types
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, Literal, Union, get_args, get_origin

from pydantic import BaseModel
from pydantic.fields import FieldInfo

from ppcdm_ctrl.model.params import Rig

#: name suffix -> unit, longest first where one suffix ends another
UNIT_SUFFIXES: tuple[tuple[str, str], ...] = (
    ("_m_s_per_n", "m/s per N"),
    ("_deg2_s3", "deg²/s³"),
    ("_n_s_m", "N·s/m"),
    ("_n_m_s", "N·m·s"),
    ("_kg_m2", "kg·m²"),
    ("_rad_s", "rad/s"),
    ("_deg_s", "deg/s"),
    ("_per_s", "1/s"),
    ("_m_s2", "m/s²"),
    ("_m_s", "m/s"),
    ("_n_m", "N·m"),
    ("_n_s", "N/s"),
    ("_deg", "deg"),
    ("_kg", "kg"),
    ("_hz", "Hz"),
    ("_mb", "MB"),
    ("_m", "m"),
    ("_n", "N"),
    ("_s", "s"),
)
#: keys whose name suffix is not their unit (key path as in the file -> unit, "" for none)
UNIT_OVERRIDES: dict[str, str] = {
    "controller.acat.k_x_s": "",  # the coefficient of axis x_S, dimensionless
    "controller.acat.k_y_s": "",
    "controller.hold.stiffness_n_m": "N/m",
    "hal.bus.bitrate": "bit/s",
}

#: the documents and their top-level models: (title, model, how the file says its kind)
DOCUMENTS: tuple[tuple[str, type[BaseModel], str], ...] = (
    ("Rig file", Rig, "`kind: rig` (`config/rig.yaml`, `config/demo.yaml`)"),
)

HEADER = """# Configuration reference

Generated from the pydantic models by `python -m ppcdm_ctrl.model.reference
docs/config-reference.md`; `tests/ppcdm_ctrl/model/test_reference.py` fails when this file is out
of date with them. Do not edit it by hand: change the model's field (its `description`, bounds or
default) and regenerate. How the files are used: [configuration.md](configuration.md).

Every key is optional unless its default says *required*; unknown keys are refused, values are
strictly typed (no `"1"` for `1`), and floats must be finite.
"""


def unit_of(path: str) -> str:
    """The unit of the key at *path*, from its name (or :data:`UNIT_OVERRIDES`)."""
    if path in UNIT_OVERRIDES:
        return UNIT_OVERRIDES[path]
    name = path.rsplit(".", 1)[-1]
    for suffix, unit in UNIT_SUFFIXES:
        if name.endswith(suffix):
            return unit
    return ""


def type_name(annotation: Any) -> str:
    """A reader's spelling of a field's type."""
    origin = get_origin(annotation)
    if origin is Literal:
        return " \\| ".join(f"`{a}`" for a in get_args(annotation))
    if origin in (Union, types.UnionType):
        parts = [type_name(a) for a in get_args(annotation) if a is not type(None)]
        none = type(None) in get_args(annotation)
        return " or ".join(parts) + (" or none" if none else "")
    if origin is dict:
        key, value = get_args(annotation)
        return f"mapping of {type_name(key)} to {type_name(value)}"
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return "section"
    if annotation is str:
        return "text"
    return getattr(annotation, "__name__", str(annotation))


def range_of(info: FieldInfo) -> str:
    """The bounds the field declares (ge/gt/le/lt, a minimum length)."""
    out = []
    for m in info.metadata:
        for attr, sign in (("gt", ">"), ("ge", "≥"), ("lt", "<"), ("le", "≤")):
            bound = getattr(m, attr, None)
            if bound is not None:
                out.append(f"{sign} {_number(bound)}")
        if getattr(m, "min_length", None):
            out.append("non-empty")
    return ", ".join(out)


def _number(value: float) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def default_text(value: Any) -> str:
    """A default as the YAML file would spell it."""
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return _number(value)
    if isinstance(value, dict):
        return "{}" if not value else str(value)
    if isinstance(value, str):
        return f"`{value}`" if value else '`""`'
    return str(value)


def _section_model(annotation: Any) -> type[BaseModel] | None:
    """The model of a field that is a section (or an optional one)."""
    for arg in (annotation, *get_args(annotation)):
        if isinstance(arg, type) and issubclass(arg, BaseModel):
            return arg
    return None


def _doc(model: type[BaseModel]) -> str:
    """The model's docstring as one paragraph (its first)."""
    text = inspect.cleandoc(model.__doc__ or "").replace("``", "`")
    return " ".join(text.split("\n\n", 1)[0].split())


def sections(
    model: type[BaseModel], instance: BaseModel | None, prefix: str = ""
) -> Iterator[tuple[str, type[BaseModel], bool, list[tuple[str, str, str, str, str, str]]]]:
    """Each section under *model*: (key path, model, optional, rows of key, type, default,
    unit, range, description); nested sections follow their parent."""
    rows = []
    nested = []
    for name, info in model.model_fields.items():
        path = f"{prefix}{name}"
        value = (
            getattr(instance, name)
            if instance is not None
            else info.get_default(call_default_factory=True)
        )
        sub = _section_model(info.annotation)
        if sub is not None:
            nested.append((path, sub, value))
            continue
        default = "*required*" if info.is_required() else default_text(value)
        rows.append(
            (
                f"`{path}`",
                type_name(info.annotation),
                default,
                unit_of(path),
                range_of(info),
                info.description or "",
            )
        )
    yield prefix.rstrip("."), model, instance is None, rows
    for path, sub, value in nested:
        child = value if isinstance(value, BaseModel) else None
        yield from sections(sub, child, f"{path}.")


def render() -> str:
    """The whole reference, as Markdown."""
    for path in UNIT_OVERRIDES:
        _check_override(path)
    blocks = [HEADER.strip()]
    for title, model, kind in DOCUMENTS:
        blocks.append(f"## {title}\n\n{kind}. {_doc(model)}")
        for path, sub, optional, rows in sections(model, model()):
            if not rows:
                continue
            note = " (an optional section: absent by default)" if optional else ""
            head = f"### `{path}`{note}\n\n{_doc(sub)}\n\n" if path else "### Top level\n\n"
            table = [
                "| key | type | default | unit | range | description |",
                "|---|---|---|---|---|---|",
                *("| " + " | ".join(_cell(c) for c in row) + " |" for row in rows),
            ]
            blocks.append(head + "\n".join(table))
    return "\n\n".join(blocks) + "\n"


def _cell(text: str) -> str:
    return text.replace("|", "\\|") if "`" not in text and "\\|" not in text else text


def _check_override(path: str) -> None:
    """An override must name a key that exists (a renamed key would leave it stale)."""
    if not any(_key_exists(model, path) for _title, model, _kind in DOCUMENTS):
        raise ValueError(f"UNIT_OVERRIDES: {path!r} is not a key of any model")


def _key_exists(model: type[BaseModel], path: str) -> bool:
    *sections_on_the_way, last = path.split(".")
    current: type[BaseModel] | None = model
    for part in sections_on_the_way:
        if current is None or part not in current.model_fields:
            return False
        current = _section_model(current.model_fields[part].annotation)
    return current is not None and last in current.model_fields


def main(argv: Sequence[str] | None = None) -> int:
    """Write the reference to OUT (or stdout), or with ``--check`` compare OUT with it."""
    parser = argparse.ArgumentParser(prog="python -m ppcdm_ctrl.model.reference")
    parser.add_argument("out", nargs="?", help="file to write (default: stdout)")
    parser.add_argument("--check", action="store_true", help="exit 1 if OUT is out of date")
    args = parser.parse_args(argv)
    text = render()
    if args.check:
        if args.out is None:
            parser.error("--check needs OUT")
        current = Path(args.out).read_text(encoding="utf-8") if Path(args.out).exists() else ""
        if current != text:
            print(f"{args.out} is out of date: python -m ppcdm_ctrl.model.reference {args.out}")
            return 1
        return 0
    if args.out is None:
        sys.stdout.write(text)
    else:
        Path(args.out).write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
