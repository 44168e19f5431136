"""The second rig (``tests/data/second_rig/bus.yaml``) made ready to load: its two drive models
written from the Pilz PRBT DCF in ``../shared/eds/`` into a directory of the test's, and the bus
file written beside them with every other EDS path made absolute.

The PRBT is a CiA 402 joint drive for interpolated position mode; it has no target torque. The
winch drives here are that drive with what cyclic synchronous torque needs added, written as a
DCF from the vendor's file at test time (the vendor's text is read where it is, never copied
into the repository): target torque 0x6071 (INTEGER16, mappable), the motor's rated torque
0x6076, CSV and CST in its supported drive modes 0x6502, a device type (CiA 402 servo) and an
identity (0x1018; the vendor's DCF gives neither a value). Everything else is the vendor's:
its manufacturer objects, its PDO counts and defaults, data types, DCF values and syntax.

Two models: ``prbt-winch-write.dcf`` keeps the vendor's writable PDO mappings (the master
writes them); ``prbt-winch-fixed.dcf`` has its TPDO mappings fixed (read-only, the vendor's
default mapping: statusword, torque actual, position actual).
"""

from __future__ import annotations

import configparser
import copy
import re
from pathlib import Path
from typing import Any

import yaml
from bus_files import REPO, shared_eds_dir, write_bus

TEMPLATE = REPO / "tests" / "data" / "second_rig" / "bus.yaml"
VENDOR_DCF = "prbt_0_1.dcf"
VENDOR_ID = 0x00000E2A  # a stand-in: the vendor's DCF gives no identity values
REVISION = 0x00000101
# model -> (product code, rated torque in mN m, TPDO mapping fixed)
MODELS = {
    "prbt-winch-write.dcf": (0x00010401, 320, False),
    "prbt-winch-fixed.dcf": (0x00010402, 450, True),
}
CIA402_SERVO = 0x00020192
# the vendor's 0x6502 (modes 1, 2, 7) plus CSV (9) and CST (10)
SUPPORTED_MODES = 0x00000043 | (1 << 8) | (1 << 9)
_PDO_MAPPING = re.compile(r"^1A0[0-3](sub[0-9A-Fa-f]+)?$")


def _read(path: Path) -> configparser.RawConfigParser:
    dcf = configparser.RawConfigParser(strict=False)
    dcf.optionxform = str  # type: ignore[assignment,method-assign]  # keep the keys' case
    dcf.read(path, encoding="latin-1")
    return dcf


def _object(dcf: configparser.RawConfigParser, index: int, **keys: str) -> None:
    section = f"{index:04X}"
    if not dcf.has_section(section):
        dcf.add_section(section)
        listed = "OptionalObjects"
        n = int(dcf.get(listed, "SupportedObjects"), 0) + 1
        dcf.set(listed, "SupportedObjects", str(n))
        dcf.set(listed, str(n), f"0x{index:04X}")
    for key, value in keys.items():
        dcf.set(section, key, value)


def winch_dcf(vendor: Path, dest: Path, product_code: int, rated_mnm: int, fixed: bool) -> Path:
    """Write the vendor's DCF with the torque-mode objects (module docstring) to *dest*."""
    dcf = _read(vendor)
    _object(dcf, 0x1000, DefaultValue=f"0x{CIA402_SERVO:08X}")
    for sub, value in ((1, VENDOR_ID), (2, product_code), (3, REVISION)):
        dcf.set(f"1018sub{sub}", "DefaultValue", f"0x{value:08X}")
    _object(dcf, 0x6502, DefaultValue=f"0x{SUPPORTED_MODES:08X}")
    var = {"ObjectType": "0x7", "PDOMapping": "1"}
    _object(
        dcf, 0x6071, ParameterName="target_torque", DataType="0x0003", AccessType="rww",
        DefaultValue="0", **var,
    )  # fmt: skip
    _object(
        dcf, 0x6076, ParameterName="motor_rated_torque", DataType="0x0007", AccessType="rw",
        DefaultValue=str(rated_mnm), ObjectType="0x7", PDOMapping="0",
    )  # fmt: skip
    if fixed:  # the vendor's default TPDO mappings, read-only
        for section in dcf.sections():
            if _PDO_MAPPING.match(section) and dcf.has_option(section, "AccessType"):
                dcf.set(section, "AccessType", "ro")
                dcf.remove_option(section, "ParameterValue")
    dcf.set("FileInfo", "FileName", dest.name)
    dcf.set("FileInfo", "Description", f"{dcf.get('FileInfo', 'Description')}, torque-mode winch")
    with dest.open("w", encoding="latin-1") as out:
        dcf.write(out, space_around_delimiters=False)
    return dest


def second_rig_bus(directory: Path) -> Path:
    """Write the second rig's drive DCFs and bus file into *directory*; the bus file's path.

    :raises FileNotFoundError: no ``../shared/eds/`` with the vendor's DCF (the caller skips).
    """
    shared = shared_eds_dir()
    if shared is None:
        raise FileNotFoundError("no ../shared/eds/ beside the checkout (set PPCDM_SHARED_EDS)")
    for name, (product, rated, fixed) in MODELS.items():
        winch_dcf(shared / VENDOR_DCF, directory / name, product, rated, fixed)
    data: dict[str, Any] = copy.deepcopy(yaml.safe_load(TEMPLATE.read_text()))
    for node in data["nodes"].values():
        if node["eds"] not in MODELS:
            node["eds"] = str((TEMPLATE.parent / node["eds"]).resolve())
    return write_bus(directory / "second_rig.yaml", data)
