"""``ppcdm check-config`` loads and compiles the rig's bus file (``hal.bus_file``, else the
shipped scale rig's) and bus files given directly: bad input exits 2 naming the file and key,
and nothing is sent on a bus (no python-can bus is opened)."""

from __future__ import annotations

from pathlib import Path

import can
import pytest
import yaml
from bus_files import scale_rig_bus, write_bus

from ppcdm_ctrl.cli.main import EXIT_BAD_INPUT, EXIT_OK, main


@pytest.fixture(autouse=True)
def no_bus(monkeypatch: pytest.MonkeyPatch) -> None:
    """check-config must never open a CAN bus."""

    def refuse(*args, **kwargs):
        raise AssertionError("check-config opened a CAN bus")

    monkeypatch.setattr(can, "Bus", refuse)


def _check(capsys: pytest.CaptureFixture[str], *files: Path) -> tuple[int, str, str]:
    rc = main(["check-config", *map(str, files)])
    out, err = capsys.readouterr()
    return rc, out, err


def _rig_with_bus(tmp_path: Path, rig_yaml: dict, bus_file: str) -> Path:
    rig_yaml["hal"]["bus_file"] = bus_file
    path = tmp_path / "rig.yaml"
    path.write_text(yaml.safe_dump(rig_yaml))
    return path


def test_a_rig_file_names_its_bus_file_relative_to_itself(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, rig_yaml: dict
) -> None:
    (tmp_path / "bus").mkdir()
    write_bus(tmp_path / "bus" / "mine.yaml", scale_rig_bus())
    rig = _rig_with_bus(tmp_path, rig_yaml, "bus/mine.yaml")
    rc, out, err = _check(capsys, rig)
    assert (rc, err) == (EXIT_OK, "")
    assert out.strip() == f"{rig}: ok (rig)"


def test_a_bad_bus_file_fails_the_rig_file(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, rig_yaml: dict
) -> None:
    data = scale_rig_bus()
    data["nodes"]["winch-1"]["tpdos"][0]["objects"][0]["index"] = 0x6042  # not in its EDS
    bus = write_bus(tmp_path / "bus.yaml", data)
    rig = _rig_with_bus(tmp_path, rig_yaml, "bus.yaml")
    rc, out, err = _check(capsys, rig)
    assert rc == EXIT_BAD_INPUT and out == ""
    assert err.strip() == (
        f"{bus}: nodes.winch-1.tpdos[0].objects[0].index: object 0x6042:0 (statusword) is not "
        "in winch_drive.eds: map an object the device has (see its EDS)"
    )


def test_a_missing_bus_file_is_named(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, rig_yaml: dict
) -> None:
    rig = _rig_with_bus(tmp_path, rig_yaml, "no-such-bus.yaml")
    rc, _, err = _check(capsys, rig)
    assert rc == EXIT_BAD_INPUT
    assert err.strip() == f"{tmp_path / 'no-such-bus.yaml'}: file not found"


def test_a_bus_file_checked_directly(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    good = write_bus(tmp_path / "good.yaml", scale_rig_bus())
    data = scale_rig_bus()
    data["nodes"]["ship-motion"]["node_id"] = 1
    bad = write_bus(tmp_path / "bad.yaml", data)
    rc, out, err = _check(capsys, good, bad)
    assert rc == EXIT_BAD_INPUT
    assert out.strip() == f"{good}: ok (bus)"
    assert f"{bad}: nodes.ship-motion.node_id: value 1 is not allowed: node winch-1 has it" in err


def test_the_rig_file_is_checked_against_its_bus(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, rig_yaml: dict
) -> None:
    data = scale_rig_bus()
    data["nodes"]["winch-2"]["heartbeat_ms"] = 500
    write_bus(tmp_path / "bus.yaml", data)
    rig = _rig_with_bus(tmp_path, rig_yaml, "bus.yaml")
    rc, _, err = _check(capsys, rig)
    assert rc == EXIT_BAD_INPUT
    assert err.startswith(f"{rig}: hal.heartbeat_timeout_s: value 0.35 is not allowed with node 2")
