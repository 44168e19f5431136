"""Bus files (``kind: bus``) on their own, before any EDS is read: the schema and the checks
across keys (node ids, COB-IDs, roles, signals, scales), each refused with the file, the key
path, the value and what is allowed."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml
from bus_files import SCALE_RIG_BUS, scale_rig_bus, write_bus

from ppcdm_ctrl.model.bus_schema import (
    SIGNALS,
    Scaling,
    bus_file_of,
    default_bus_file,
    load_bus_file,
    pdo_cob_id,
)
from ppcdm_ctrl.model.config_loader import ConfigError
from ppcdm_ctrl.model.params import load_rig


def _problems(tmp_path: Path, data: dict) -> str:
    path = write_bus(tmp_path / "bus.yaml", data)
    with pytest.raises(ConfigError) as err:
        load_bus_file(path)
    text = str(err.value)
    assert all(line.startswith(f"{path}: ") for line in text.splitlines()), text
    return text


def test_the_shipped_bus_file_loads() -> None:
    bus = load_bus_file(SCALE_RIG_BUS)
    assert default_bus_file() == SCALE_RIG_BUS
    assert sorted(n.node_id for n in bus.nodes.values()) == [1, 2, 3, 10, 11, 12, 13]
    assert [n.cable for n in bus.nodes.values() if n.role == "winch_drive"] == [1, 2, 3]
    assert bus.master_node_id == 0x7F and bus.sync_cob_id == 0x80


def test_numbers_may_be_hex_strings(tmp_path: Path) -> None:
    data = scale_rig_bus()
    node = data["nodes"]["winch-1"]
    node["node_id"] = "0x01"
    node["profile"] = "0x192"
    node["tpdos"][0]["objects"][0]["index"] = "0x6041"
    node["tpdos"][0]["cob_id"] = "0x181"
    bus = load_bus_file(write_bus(tmp_path / "bus.yaml", data))
    spec = bus.nodes["winch-1"]
    assert (spec.node_id, spec.profile, spec.tpdos[0].objects[0].index) == (1, 402, 0x6041)
    assert pdo_cob_id(spec.tpdos[0], 1, tx=True) == 0x181


def test_a_number_that_is_not_one_is_named(tmp_path: Path) -> None:
    data = scale_rig_bus()
    data["nodes"]["winch-1"]["tpdos"][0]["objects"][0]["index"] = "0x60G1"
    text = _problems(tmp_path, data)
    assert "nodes.winch-1.tpdos[0].objects[0].index" in text
    assert "'0x60G1' is not a number: write it decimal (4096) or hex (0x1000)" in text


def test_a_duplicate_node_id_is_refused(tmp_path: Path) -> None:
    data = scale_rig_bus()
    data["nodes"]["ship-motion"]["node_id"] = 10
    text = _problems(tmp_path, data)
    assert (
        "nodes.ship-motion.node_id: value 10 is not allowed: node inclinometer has it already"
        in text
    )
    assert len(text.splitlines()) == 1, text  # not again for each of its COB-IDs


def test_a_duplicate_cob_id_is_refused(tmp_path: Path) -> None:
    data = scale_rig_bus()
    data["nodes"]["load-cells"]["tpdos"][0]["cob_id"] = 0x18A  # the inclinometer's TPDO1
    text = _problems(tmp_path, data)
    assert "nodes.load-cells.tpdos[0].cob_id: COB-ID 0x18A is used twice" in text
    assert "node load-cells TPDO1 and node inclinometer TPDO1" in text


def test_a_pdo_on_a_service_cob_id_is_refused(tmp_path: Path) -> None:
    data = scale_rig_bus()
    data["nodes"]["winch-2"]["rpdos"][1]["cob_id"] = 0x080  # SYNC
    text = _problems(tmp_path, data)
    assert "nodes.winch-2.rpdos[1].cob_id: COB-ID 0x080 is used twice" in text
    assert "SYNC" in text


def test_a_role_assigned_twice_is_refused(tmp_path: Path) -> None:
    data = scale_rig_bus()
    data["nodes"]["winch-3"]["cable"] = 1
    text = _problems(tmp_path, data)
    assert (
        "nodes.winch-3.role: winch_drive (cable 1) is assigned twice (also to node winch-1)" in text
    )
    assert "no node has the role winch_drive (cable 3)" in text


def test_a_missing_role_is_refused(tmp_path: Path) -> None:
    data = scale_rig_bus()
    del data["nodes"]["crane-encoder"]
    text = _problems(tmp_path, data)
    assert "nodes: no node has the role crane_encoder: the rig needs one node for each of" in text


@pytest.mark.parametrize(
    ("key", "value"),
    [("counts_per_unit", 0), ("gear_ratio", 0), ("drum_radius_m", 0.0), ("counts_per_unit", -4)],
)
def test_a_scale_of_zero_is_refused(tmp_path: Path, key: str, value: float) -> None:
    data = scale_rig_bus()
    data["nodes"]["winch-2"]["tpdos"][1]["objects"][0]["scale"][key] = value
    text = _problems(tmp_path, data)
    assert f"nodes.winch-2.tpdos[1].objects[0].scale.{key}: value {value} is not allowed" in text
    assert "greater than 0" in text


def test_a_signal_of_another_role_is_refused(tmp_path: Path) -> None:
    data = scale_rig_bus()
    data["nodes"]["inclinometer"]["tpdos"][0]["objects"][0]["signal"] = "roll"
    text = _problems(tmp_path, data)
    assert (
        "nodes.inclinometer.tpdos[0].objects[0].signal: value 'roll' belongs to a ship_motion, "
        "not a inclinometer; a inclinometer carries theta_x, theta_y" in text
    )
    assert "nodes.inclinometer.tpdos: signal 'theta_x' is not mapped" in text


def test_a_signal_in_the_wrong_direction_is_refused(tmp_path: Path) -> None:
    data = scale_rig_bus()
    node = data["nodes"]["winch-1"]
    node["tpdos"][1]["objects"].append(node["rpdos"][1]["objects"].pop())  # mode in a TPDO
    node["rpdos"].pop()
    text = _problems(tmp_path, data)
    assert (
        "nodes.winch-1.tpdos[1].objects[1].signal: 'mode' is sent by the master: it belongs in "
        "rpdos, not tpdos" in text
    )
    assert "nodes.winch-1.rpdos: signal 'mode' is not mapped: a winch_drive must carry it" in text


def test_a_signal_mapped_twice_is_refused(tmp_path: Path) -> None:
    data = scale_rig_bus()
    objs = data["nodes"]["crane-encoder"]["tpdos"][0]["objects"]
    objs[2]["signal"] = "slew"
    text = _problems(tmp_path, data)
    assert "objects[2].signal: 'slew' is mapped twice (also at nodes.crane-encoder" in text


def test_scales_where_they_belong(tmp_path: Path) -> None:
    data = scale_rig_bus()
    drive = data["nodes"]["winch-1"]
    drive["tpdos"][0]["objects"][0]["scale"] = {"unit": "rad"}  # statusword
    del drive["tpdos"][1]["objects"][0]["scale"]  # position
    data["nodes"]["load-cells"]["tpdos"][0]["objects"][3]["scale"]["unit"] = "deg"
    text = _problems(tmp_path, data)
    assert "winch-1.tpdos[0].objects[0].scale: 'statusword' is a raw CiA 402 value" in text
    assert "winch-1.tpdos[1].objects[0].scale: required for 'position' (rad)" in text
    assert (
        "load-cells.tpdos[0].objects[3].scale.unit: value 'deg' gives a angle; 'lift_tension' is "
        "a force (N): use one of N, kN" in text
    )


def test_an_auto_cob_id_beyond_pdo_4_is_refused(tmp_path: Path) -> None:
    data = scale_rig_bus()
    data["nodes"]["inclinometer"]["tpdos"][0]["number"] = 5
    text = _problems(tmp_path, data)
    assert "nodes.inclinometer.tpdos[0].cob_id: auto has no COB-ID for PDO 5" in text


@pytest.mark.parametrize(
    ("scale", "message"),
    [
        ({"unit": "N", "rated_torque_n_m": 9.0}, "rated_torque_n_m applies only to unit"),
        ({"unit": "per_mille_rated_torque"}, "rated_torque_n_m is required with unit"),
        ({"unit": "N", "gear_ratio": 3.0}, "a gearbox changes angles, speeds and torques only"),
        ({"unit": "N", "drum_radius_m": 0.1}, "drum_radius_m converts an angle to a length"),
        ({"unit": "N", "sign": 0}, "sign: value 0 is not allowed"),
    ],
)
def test_inconsistent_scalings_are_refused(tmp_path: Path, scale: dict, message: str) -> None:
    data = scale_rig_bus()
    data["nodes"]["load-cells"]["tpdos"][0]["objects"][0]["scale"] = scale
    text = _problems(tmp_path, data)
    assert "nodes.load-cells.tpdos[0].objects[0].scale" in text
    assert message in text


def test_reserved_transmission_types_are_refused(tmp_path: Path) -> None:
    data = scale_rig_bus()
    data["nodes"]["ship-motion"]["tpdos"][0]["transmission"] = 252
    text = _problems(tmp_path, data)
    assert "nodes.ship-motion.tpdos[0]: transmission: value 252 is not allowed" in text


def test_the_fail_safe_cannot_be_switched_to_no_action(tmp_path: Path) -> None:
    data = scale_rig_bus()
    data["nodes"]["winch-2"]["failsafe"]["abort_connection_option"] = 0
    text = _problems(tmp_path, data)
    assert "nodes.winch-2.failsafe.abort_connection_option: value 0 is not allowed" in text


def test_a_sensor_has_no_cable_and_a_drive_needs_one(tmp_path: Path) -> None:
    data = scale_rig_bus()
    data["nodes"]["inclinometer"]["cable"] = 2
    del data["nodes"]["winch-1"]["cable"]
    text = _problems(tmp_path, data)
    assert "nodes.inclinometer: cable: only a winch_drive has one, not a inclinometer" in text
    assert "nodes.winch-1: cable: required for a winch_drive (1, 2 or 3)" in text


def test_kind_must_be_bus(tmp_path: Path) -> None:
    data = scale_rig_bus()
    data["kind"] = "rig"
    assert "kind: value 'rig' is not allowed: a bus file needs 'bus'" in _problems(tmp_path, data)
    del data["kind"]
    assert "kind: required key is missing" in _problems(tmp_path, data)


def test_unknown_keys_are_refused(tmp_path: Path) -> None:
    data = scale_rig_bus()
    data["nodes"]["winch-1"]["tpdos"][0]["cobid"] = 0x181
    assert "nodes.winch-1.tpdos[0].cobid: unknown key" in _problems(tmp_path, data)


def test_scaling_factors() -> None:
    # a drive counting rpm at its motor behind a 10:1 gearbox: rad/s at the drum
    rpm = Scaling(unit="rpm", gear_ratio=10.0)
    assert rpm.factor() == pytest.approx(2 * math.pi / 60 / 10)
    # torque in per mille of a 2.5 N m motor behind the same gearbox: N m at the drum
    torque = Scaling(unit="per_mille_rated_torque", rated_torque_n_m=2.5, gear_ratio=10.0)
    assert torque.factor() == pytest.approx(2.5 / 1000 * 10)
    assert math.isnan(
        Scaling(unit="per_mille_rated_torque", rated_torque_n_m="from_device").factor()
    )
    assert Scaling(unit="per_mille_rated_torque", rated_torque_n_m="from_device").factor(
        9.0
    ) == pytest.approx(0.009)
    # a hoist encoder: 1024 counts per drum turn of radius 0.1 m, counting the other way
    hoist = Scaling(unit="rev", counts_per_unit=1024, drum_radius_m=0.1, sign=-1, offset=0.5)
    assert hoist.dimension() == "length"
    assert hoist.factor() == pytest.approx(-2 * math.pi * 0.1 / 1024)


def test_every_signal_names_what_it_feeds() -> None:
    for name, sig in SIGNALS.items():
        assert sig.feeds, name
        head = sig.feeds.split()[0]
        assert head.startswith(("SensorSnapshot.", "DriveCommand.", "drive")), name


def test_the_bus_file_of_a_rig_file(tmp_path: Path) -> None:
    rig = tmp_path / "rigs" / "rig.yaml"
    assert bus_file_of(rig, None) == default_bus_file()
    assert bus_file_of(rig, "bus/mine.yaml") == (tmp_path / "rigs" / "bus" / "mine.yaml")
    assert bus_file_of(rig, "/abs/bus.yaml") == Path("/abs/bus.yaml")


def test_load_rig_makes_the_bus_file_absolute(tmp_path: Path, rig_yaml: dict) -> None:
    rig_yaml["hal"]["bus_file"] = "bus/mine.yaml"
    (tmp_path / "rigs").mkdir()
    path = tmp_path / "rigs" / "rig.yaml"
    path.write_text(yaml.safe_dump(rig_yaml))
    assert load_rig(path).hal.bus_file == str(tmp_path / "rigs" / "bus" / "mine.yaml")
    rig_yaml["hal"]["bus_file"] = "/abs/bus.yaml"
    path.write_text(yaml.safe_dump(rig_yaml))
    assert load_rig(path).hal.bus_file == "/abs/bus.yaml"
