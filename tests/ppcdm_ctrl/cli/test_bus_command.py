"""``ppcdm bus scan | check | monitor`` from the command line: exit codes, messages, JSON.

The default tier needs no rig: bad input (exit 2), a daemon's lock (exit 1), a silent bus
(exit 1, a message, no traceback). Against the emulated rig: ``hil``.
"""

from __future__ import annotations

import json
import os
import uuid
from pathlib import Path

import pytest
import yaml
from bus_files import scale_rig_bus, write_bus
from emulated_bus import emulated_rig, nodes_operational

from hal.canopen import profile as p
from ppcdm_ctrl.cli.main import EXIT_BAD_INPUT, EXIT_FAILURE, EXIT_OK, main
from ppcdm_ctrl.runtime.latch import StateDir

hil = pytest.mark.hil


@pytest.fixture
def config(rig_yaml: dict, tmp_path: Path) -> Path:
    """config/rig.yaml with its state directory in tmp_path."""
    rig_yaml["daemon"]["state_dir"] = str(tmp_path / "state")
    path = tmp_path / "rig.yaml"
    path.write_text(yaml.safe_dump(rig_yaml))
    return path


def _with_bus_file(config: Path, bus: dict) -> Path:
    """The rig file *config* pointing at a bus file with *bus* beside it."""
    write_bus(config.parent / "bus.yaml", bus)
    data = yaml.safe_load(config.read_text())
    data["hal"]["bus_file"] = "bus.yaml"
    config.write_text(yaml.safe_dump(data))
    return config


def _silent() -> str:
    return f"virtual:ppcdm-silent-{uuid.uuid4().hex}"


@pytest.mark.parametrize(
    "argv",
    [
        ["bus", "scan", "--bus", "nosuch:x"],
        ["bus", "check", "--bus", "socketcan"],
        ["bus", "monitor", "--bus", "udp_multicast:[ff02::1]:5000"],
    ],
)
def test_a_bad_bus_spec_exits_2(argv, config: Path, capsys) -> None:
    argv = [*argv, "--config", str(config)]
    assert main(argv) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.startswith(f"ppcdm bus {argv[1]}: --bus") and "Traceback" not in err


def test_a_bad_config_exits_2(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "rig.yaml"
    bad.write_text("kind: rig\nhal: {bus: {interface: virtual, bitrate: 7}}\n")
    assert main(["bus", "check", "--config", str(bad), "--bus", _silent()]) == EXIT_BAD_INPUT
    assert "hal.bus.bitrate" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["check", "monitor"])
def test_a_bad_bus_file_exits_2_before_the_bus_is_opened(command, config: Path, capsys) -> None:
    bus = scale_rig_bus()
    bus["nodes"]["winch-2"]["node_id"] = 1
    config = _with_bus_file(config, bus)
    # a bus spec that cannot be opened: exit 2 (not 1) shows the bus was never tried
    argv = ["bus", command, "--config", str(config), "--bus", "socketcan:nosuchcan9"]
    assert main(argv) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "bus.yaml" in err and "nodes.winch-2.node_id" in err


@pytest.mark.parametrize("command", ["scan", "check", "monitor"])
def test_a_daemons_lock_is_refused(command: str, config: Path, tmp_path: Path, capsys) -> None:
    state = StateDir(tmp_path / "state")
    state.acquire()
    try:
        code = main(["bus", command, "--config", str(config), "--bus", _silent()])
    finally:
        state.release()
    assert code == EXIT_FAILURE
    err = capsys.readouterr().err
    assert f"a ppcdm daemon (pid {os.getpid()}) holds {tmp_path / 'state'}" in err


def test_scan_of_a_silent_bus_exits_1_with_a_message(config: Path, capsys) -> None:
    code = main(["bus", "scan", "--config", str(config), "--bus", _silent(), "--timeout", "0.2"])
    assert code == EXIT_FAILURE
    out = capsys.readouterr()
    assert "no CANopen node on virtual:" in out.err and "within 0.2 s" in out.err
    assert out.out == "" and "Traceback" not in out.err


def test_monitor_of_a_silent_bus_exits_1_with_a_message(config: Path, capsys) -> None:
    argv = ["bus", "monitor", "--config", str(config), "--bus", _silent(), "--timeout", "0.2"]
    assert main(argv) == EXIT_FAILURE
    err = capsys.readouterr().err
    assert "no SYNC on virtual:" in err and "--sync HZ" in err


@pytest.mark.parametrize("spec", ["socketcan:nosuchcan9", "pcan:PCAN_USBBUS1", "kvaser:0"])
def test_an_adapter_or_driver_that_is_not_there_exits_1(spec: str, config: Path, capsys) -> None:
    assert main(["bus", "scan", "--config", str(config), "--bus", spec]) == EXIT_FAILURE
    err = capsys.readouterr().err
    assert f"ppcdm bus scan: cannot open CAN bus {spec}" in err and "Traceback" not in err


@pytest.fixture(scope="module")
def rig_bus():
    with emulated_rig() as (emulated, channel):
        yield emulated, f"virtual:{channel}"


@hil
def test_scan_prints_the_seven_nodes(rig_bus, config: Path, capsys) -> None:
    _, bus = rig_bus
    argv = ["bus", "scan", "--config", str(config), "--bus", bus, "--timeout", "0.35"]
    assert main([*argv, "--json"]) == EXIT_OK
    doc = json.loads(capsys.readouterr().out)
    assert [n["node_id"] for n in doc["nodes"]] == list(p.ALL_IDS)
    assert doc["nodes"][0]["profile_name"] == "CiA 402 drive"
    assert main(argv) == EXIT_OK
    table = capsys.readouterr().out
    assert "7 node(s)" in table and "ppcdm load-cell amplifier, 4 channels" in table


@hil
def test_check_passes_and_fails_by_exit_code(rig_bus, config: Path, capsys) -> None:
    emulated, bus = rig_bus
    argv = ["bus", "check", "--config", str(config), "--bus", bus]
    assert main(argv) == EXIT_OK
    assert "passed" in capsys.readouterr().out.splitlines()[-1]
    emulated.silence(p.CRANE_ENCODER_ID)
    try:
        assert main([*argv, "--json"]) == EXIT_FAILURE
    finally:
        emulated.restore()
    doc = json.loads(capsys.readouterr().out)
    assert doc["passed"] is False and doc["counts"]["ABSENT"] == 1
    absent = [r for r in doc["rows"] if r["status"] == "ABSENT"]
    assert [r["node_id"] for r in absent] == [p.CRANE_ENCODER_ID]


@hil
def test_monitor_prints_a_json_line_per_cycle(rig_bus, config: Path, capsys) -> None:
    emulated, bus = rig_bus
    argv = ["bus", "monitor", "--config", str(config), "--bus", bus, "--duration", "0.4"]
    with nodes_operational(emulated, bus.partition(":")[2]):
        assert main([*argv, "--sync", "50", "--json"]) == EXIT_OK
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert len(lines) >= 5
    assert [d["sync"] for d in lines] == list(range(lines[0]["sync"], lines[-1]["sync"] + 1))
    crane = lines[-1]["nodes"]["crane-encoder"]
    assert crane["luff_deg"] == pytest.approx(emulated.rig.crane.luff_deg, abs=0.02)
    assert lines[-1]["nodes"]["winch-1"]["state"] == "SWITCH ON DISABLED"


@hil
def test_check_fails_on_a_bus_file_with_a_wrong_product_code_or_mapping(
    rig_bus, config: Path, capsys
) -> None:
    _, bus = rig_bus
    data = scale_rig_bus()
    data["nodes"]["winch-2"]["identity"]["product_code"] = "0x00001234"
    objects = data["nodes"]["load-cells"]["tpdos"][0]["objects"]
    objects[0], objects[1] = objects[1], objects[0]  # cables I and II swapped
    config = _with_bus_file(config, data)
    assert main(["bus", "check", "--config", str(config), "--bus", bus, "--json"]) == EXIT_FAILURE
    doc = json.loads(capsys.readouterr().out)
    failing = {(r["node"], r["item"]): r for r in doc["rows"] if r["status"] != "OK"}
    assert set(failing) == {
        ("winch-2", "product code (0x1018:2)"),
        ("load-cells", "TPDO1 mapping (0x1A00)"),
    }
    assert {r["status"] for r in failing.values()} == {"MISMATCH"}
    assert failing[("winch-2", "product code (0x1018:2)")]["expected"] == "0x00001234"
    assert failing[("load-cells", "TPDO1 mapping (0x1A00)")]["found"].startswith("6100:01/16")
    # the same mapping written by the master at configure: not a failure of the check
    data["nodes"]["winch-2"]["identity"]["product_code"] = 1
    data["nodes"]["load-cells"]["tpdos"][0]["mapping"] = "write"
    config = _with_bus_file(config, data)
    assert main(["bus", "check", "--config", str(config), "--bus", bus]) == EXIT_OK
    out = capsys.readouterr().out
    assert "CONFIGURE" in out and "passed" in out.splitlines()[-1]
