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
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal, Union, get_args, get_origin

from pydantic import BaseModel, BeforeValidator
from pydantic.fields import FieldInfo

from ppcdm_ctrl.model.bus_schema import BusFile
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
    ("Bus file", BusFile, "`kind: bus` (`config/bus/scale_rig.yaml`; [bus-file.md](bus-file.md))"),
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
    if origin is Annotated:
        return type_name(get_args(annotation)[0])
    if origin is Literal:
        return " \\| ".join(f"`{a}`" for a in get_args(annotation))
    if origin in (Union, types.UnionType):
        parts = [type_name(a) for a in get_args(annotation) if a is not type(None)]
        none = type(None) in get_args(annotation)
        return " or ".join(parts) + (" or none" if none else "")
    if origin is dict:
        key, value = get_args(annotation)
        return f"mapping of {type_name(key)} to {type_name(value)}"
    if origin is list:
        (item,) = get_args(annotation)
        return f"list of {type_name(item)}"
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return "section"
    if annotation is str:
        return "text"
    return getattr(annotation, "__name__", str(annotation))


def range_of(info: FieldInfo) -> str:
    """The bounds the field declares (ge/gt/le/lt; a text's or a container's length)."""
    out = []
    low: int | None = None
    high: int | None = None
    hexa = takes_hex(info)
    for m in info.metadata:
        for attr, sign in (("gt", ">"), ("ge", "≥"), ("lt", "<"), ("le", "≤")):
            bound = getattr(m, attr, None)
            if bound is not None:
                out.append(f"{sign} {_number(bound, hexa)}")
        low = getattr(m, "min_length", None) or low
        high = getattr(m, "max_length", None) or high
    if _is_text(info.annotation):
        out += ["non-empty"] if low else []
        out += [f"at most {high} characters"] if high is not None else []
    elif low or high is not None:
        out.append(f"{low or 0}..{high if high is not None else 'any'} entries")
    return ", ".join(out)


def _is_text(annotation: Any) -> bool:
    return annotation is str or (
        get_origin(annotation) in (Union, types.UnionType) and str in get_args(annotation)
    )


def takes_hex(info: FieldInfo) -> bool:
    """A field whose integer may be written as hex text (the bus file's ``Int``: a before-
    validator that reads ``"0x6041"``): its bounds and default are shown in hex too."""

    def has_reader(items: Sequence[Any]) -> bool:
        return any(isinstance(m, BeforeValidator) for m in items)

    if has_reader(info.metadata):
        return True
    return any(
        get_origin(a) is Annotated and has_reader(get_args(a)[1:])
        for a in get_args(info.annotation)
    )


def _number(value: Any, hexa: bool = False) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if hexa and isinstance(value, int) and abs(value) >= 0x100:
        return f"{value} ({'-' if value < 0 else ''}0x{abs(value):X})"
    return str(value)


def default_text(value: Any, hexa: bool = False) -> str:
    """A default as the YAML file would spell it (*hexa*: an integer also in hex)."""
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float | int):
        return _number(value, hexa)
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


Row = tuple[str, str, str, str, str, str]


@dataclass(frozen=True)
class SectionRows:
    """One table: the section's key path, model, how it appears in its parent, its rows."""

    path: str
    model: type[BaseModel]
    note: str
    rows: list[Row]


def _container(annotation: Any) -> str:
    """``list`` or ``dict`` when the field holds several sections, else ``""``."""
    for arg in (annotation, *get_args(annotation)):
        origin = get_origin(arg)
        if origin in (list, dict) and _section_model(arg) is not None:
            return "list" if origin is list else "dict"
    return ""


def sections(
    model: type[BaseModel], instance: BaseModel | None, prefix: str = "", note: str = ""
) -> Iterator[SectionRows]:
    """Each section under *model*, nested ones after their parent. *instance* gives the
    defaults in force (None: the class's own, for a section with no default instance)."""
    rows: list[Row] = []
    nested: list[tuple[str, type[BaseModel], BaseModel | None, str]] = []
    for name, info in model.model_fields.items():
        path = f"{prefix}{name}"
        if instance is not None:
            value = getattr(instance, name)
        elif info.is_required():
            value = None
        else:
            value = info.get_default(call_default_factory=True)
        default = "*required*" if info.is_required() else default_text(value, takes_hex(info))
        sub = _section_model(info.annotation)
        kind = _container(info.annotation)
        if sub is not None:
            if kind == "list":
                child_path, child_note = f"{path}[]", "a list: one entry each"
            elif kind == "dict":
                child_path, child_note = f"{path}.<name>", "a mapping: one entry per name"
            else:
                child_path = path
                absent = value is None and not info.is_required()
                child_note = "an optional section: absent by default" if absent else ""
            child = value if isinstance(value, BaseModel) else None
            nested.append((child_path, sub, child, child_note))
            if kind == "" and not info.description:
                continue  # a plain section: its own table says it all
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
    yield SectionRows(prefix.rstrip("."), model, note, rows)
    for child_path, sub, child, child_note in nested:
        yield from sections(sub, child, f"{child_path}.", child_note)


def render() -> str:
    """The whole reference, as Markdown."""
    for path in UNIT_OVERRIDES:
        _check_override(path)
    blocks = [HEADER.strip()]
    for title, model, kind in DOCUMENTS:
        blocks.append(f"## {title}\n\n{kind}. {_doc(model)}")
        for sec in sections(model, _default_instance(model)):
            if not sec.rows:
                continue
            note = f" ({sec.note})" if sec.note else ""
            head = (
                f"### `{sec.path}`{note}\n\n{_doc(sec.model)}\n\n"
                if sec.path
                else "### Top level\n\n"
            )
            table = [
                "| key | type | default | unit | range | description |",
                "|---|---|---|---|---|---|",
                *("| " + " | ".join(_cell(c) for c in row) + " |" for row in sec.rows),
            ]
            blocks.append(head + "\n".join(table))
    return "\n\n".join(blocks) + "\n"


def _default_instance(model: type[BaseModel]) -> BaseModel | None:
    """The model with every default, or None when it has required keys (a bus file)."""
    if any(info.is_required() for info in model.model_fields.values()):
        return None
    return model()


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
