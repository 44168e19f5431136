"""The CAN master's configure() against the emulated rig on python-can's virtual bus, driven by
the bus file: the scale rig as shipped, a PDO mapping the master writes (CiA 301 procedure),
the rated torque read from 0x6076, and an identity, profile or mapping that differs from the bus
file refused with a message naming node, object and values."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from pathlib import Path

import pytest
from bus_files import scale_rig_bus, write_bus

from hal.canopen import profile as p
from hal.canopen.backend import CanBackend
from hal.canopen.bus_layout import BusLayout, load_bus_layout
from hal.errors import HalConfigurationError
from hal.types import DriveCommand, DriveMode, SensorSnapshot
from ppcdm_ctrl.model.bus_schema import default_bus_file
from ppcdm_ctrl.model.params import Rig
from ppcdm_ctrl.tools.hil import virtual_pair
from sim_plant.devices import EmulatedRig
from sim_plant.scenario import Scenario

RIG = Rig()
PERIOD_S = 1.0 / RIG.controller.rate_hz


@contextlib.contextmanager
def rig_and_master(layout: BusLayout | None = None) -> Iterator[tuple[EmulatedRig, CanBackend]]:
    """The emulated scale rig and a CAN backend for *layout* (the shipped one by default) on
    one fresh virtual channel; both closed afterwards."""
    rig_bus, ctl_bus, _ = virtual_pair()
    emu = EmulatedRig(rig_bus, RIG, Scenario(name="configure", duration_s=5.0), PERIOD_S, "sync")
    backend = CanBackend.from_rig(RIG, bus=ctl_bus, layout=layout)
    try:
        yield emu, backend
    finally:
        backend.close()
        emu.close()
        ctl_bus.shutdown()
        rig_bus.shutdown()


def _layout(tmp_path: Path, data: dict) -> BusLayout:
    return load_bus_layout(write_bus(tmp_path / "bus.yaml", data))


def _u32(value: int) -> bytes:
    return value.to_bytes(4, "little")


def test_the_scale_rig_configures_and_reads_the_rated_torque() -> None:
    with rig_and_master() as (emu, backend):
        emu.drives[1].set_data(p.RATED_TORQUE, 0, _u32(12_000))  # drive 2: 12 N m
        assert math.isnan(backend.layout.drives[1].signals["torque"].scale)  # until configure
        backend.configure()
        drives = backend.layout.drives
        assert drives[0].signals["torque"].scale == pytest.approx(p.TORQUE_SCALE_N_M)
        assert drives[1].signals["torque"].scale == pytest.approx(0.012)
        assert drives[1].signals["target_torque"].scale == pytest.approx(0.012)
        # the fail-safe as the bus file says (and as before the bus file)
        node = emu.drives[0]
        assert node.sdo[p.ABORT_CONNECTION_OPTION].raw == p.ABORT_QUICK_STOP
        assert node.sdo[p.QUICK_STOP_OPTION].raw == p.QUICK_STOP_RAMP_THEN_DISABLED
        assert node.sdo[p.HEARTBEAT_CONSUMER][1].raw == p.heartbeat_consumer_entry(
            p.MASTER_NODE_ID, p.MASTER_HEARTBEAT_CONSUMER_MS
        )
        # the pretension torque goes out in drive 2's own per-mille
        backend.activate()
        hold = backend.hold_torque_n_m
        assert emu.drives[1].sdo[p.TARGET_TORQUE].raw == round(hold / 0.012)
        assert emu.drives[0].sdo[p.TARGET_TORQUE].raw == round(hold / p.TORQUE_SCALE_N_M)


def test_a_mapping_the_master_writes(tmp_path: Path) -> None:
    """Drive 2's TPDO1 reordered (velocity before torque) on a COB-ID of its own, every 2nd
    SYNC, written by the master: the device takes it and the master decodes it."""
    data = scale_rig_bus()
    tpdo1 = data["nodes"]["winch-2"]["tpdos"][0]
    tpdo1["objects"] = [tpdo1["objects"][i] for i in (0, 2, 1)]
    tpdo1.update(mapping="write", cob_id=0x1A2, transmission=2)
    layout = _layout(tmp_path, data)
    with rig_and_master(layout) as (emu, backend):
        backend.configure()
        channel = emu.drives[1].tpdos[0]
        assert channel.cob_id == 0x1A2 and channel.valid and channel.trans_type == 2
        assert channel.objects == (
            (p.STATUSWORD, 0, 16),
            (p.VELOCITY_ACTUAL, 0, 32),
            (p.TORQUE_ACTUAL, 0, 16),
        )
        backend.activate()
        cmd = DriveCommand(enable=True, mode=DriveMode.TORQUE, torque_n_m=[0.4, 0.5, 0.6])
        snap = SensorSnapshot()
        for k in range(6):
            backend.write(k * PERIOD_S, cmd)
            assert emu.wait_answered(k + 1, 2.0)
        backend.read(6 * PERIOD_S, snap)
        slot = backend.cache.drives[2]
        assert p.cia402_state(slot.statusword) == "OPERATION ENABLED"
        # torque actual follows the commanded torque (the drive's torque loop): within a count
        assert slot.torque_n_m == pytest.approx(0.5, abs=p.TORQUE_SCALE_N_M)
        assert backend.cache.malformed == 0


@pytest.mark.parametrize(
    ("node", "edit", "message"),
    [
        (
            "winch-3",
            {"identity": {"vendor_id": 0, "product_code": 7}},
            "node 3 (winch-3, winch_drive cable 3): product code 0x1018:2 is 0x00000001; the "
            "bus file wants 0x00000007: is this the right device? refusing to start",
        ),
        (
            "load-cells",
            {"identity": {"vendor_id": 0x1234, "product_code": 3}},
            "node 11 (load-cells, load_cell): vendor id 0x1018:1 is 0x00000000; the bus file "
            "wants 0x00001234",
        ),
        (
            "inclinometer",
            {"identity": {"vendor_id": 0, "product_code": 2, "revision": 0x20000}},
            "node 10 (inclinometer, inclinometer): revision 0x1018:3 is 0x00010000; the bus "
            "file wants 0x00020000",
        ),
    ],
)
def test_an_identity_mismatch_is_refused(
    tmp_path: Path, node: str, edit: dict, message: str
) -> None:
    data = scale_rig_bus()
    data["nodes"][node].update(edit)
    with (
        rig_and_master(_layout(tmp_path, data)) as (_, backend),
        pytest.raises(HalConfigurationError) as err,
    ):
        backend.configure()
    assert message in str(err.value)


def test_the_profile_is_the_low_16_bits_of_the_device_type() -> None:
    with rig_and_master() as (emu, backend):
        # a drive that reports additional information in the high word (a vendor's 0xFFFF0192)
        emu.drives[0].set_data(0x1000, 0, _u32(0xFFFF0192))
        emu.sensors[3].set_data(0x1000, 0, _u32(0x00020191))  # the crane encoder: profile 401
        with pytest.raises(HalConfigurationError) as err:
            backend.configure()
    assert str(err.value) == (
        "node 13 (crane-encoder, crane_encoder): device type 0x1000 is 0x00020191, profile 401 "
        "(its low 16 bits); the bus file wants profile 406: refusing to start"
    )


def test_a_mapping_that_differs_from_the_bus_file_is_refused() -> None:
    with rig_and_master() as (emu, backend):
        # the ship-motion sensor maps roll rate where the bus file has pitch
        emu.sensors[2].set_data(0x1A00, 2, _u32((p.SHIP_VALUES << 16) | (3 << 8) | 16))
        with pytest.raises(HalConfigurationError) as err:
            backend.configure()
    assert str(err.value) == (
        "node 12 (ship-motion, ship_motion): tpdo1 mapping 0x1A00 reads [0x62000110, "
        "0x62000310, 0x62000310, 0x62000410]; the bus file wants [0x62000110, 0x62000210, "
        "0x62000310, 0x62000410]: refusing to start"
    )


def test_a_transmission_type_that_differs_is_refused() -> None:
    with rig_and_master() as (emu, backend):
        emu.drives[2].set_data(0x1801, 2, bytes([1]))  # position every SYNC, not every 10th
        with pytest.raises(HalConfigurationError) as err:
            backend.configure()
    assert str(err.value) == (
        "node 3 (winch-3, winch_drive cable 3): tpdo2 transmission type 0x1801:2 reads 1; the "
        "bus file wants 10: refusing to start"
    )


def test_a_rated_torque_of_zero_is_refused() -> None:
    with rig_and_master() as (emu, backend):
        # a drive that reads 0 (the emulated one refuses to be set so: write its store)
        emu.drives[2].data_store.setdefault(p.RATED_TORQUE, {})[0] = _u32(0)
        with pytest.raises(HalConfigurationError, match=r"node 3 .*rated torque 0x6076 reads 0"):
            backend.configure()


def test_the_bus_files_sdo_writes_are_applied(tmp_path: Path) -> None:
    data = scale_rig_bus()
    data["nodes"]["winch-1"]["heartbeat_ms"] = 50
    data["nodes"]["winch-1"]["sdo"] = [{"index": "0x6085", "value": 123_456, "name": "decel"}]
    data["nodes"]["winch-1"]["failsafe"]["quick_stop_option"] = None  # else 0x6085 is the rig's
    with rig_and_master(_layout(tmp_path, data)) as (emu, backend):
        backend.configure()
        assert emu.drives[0].sdo[0x1017].raw == 50
        assert emu.drives[0].sdo[p.QUICK_STOP_DECELERATION].raw == 123_456
        assert emu.drives[1].sdo[0x1017].raw == p.HEARTBEAT_PERIOD_MS


def test_the_default_layout_is_the_shipped_bus_file() -> None:
    backend = CanBackend(0.025)
    assert backend.layout.path == default_bus_file()
    assert [d.node_id for d in backend.layout.drives] == list(p.DRIVE_IDS)


def test_from_rig_takes_the_rig_files_bus_file(tmp_path: Path) -> None:
    data = scale_rig_bus()
    data["name"] = "mine"
    bus = write_bus(tmp_path / "mine.yaml", data)
    rig = Rig.model_validate({"hal": {"bus_file": str(bus)}})
    assert CanBackend.from_rig(rig).layout.name == "mine"
    missing = Rig.model_validate({"hal": {"bus_file": str(tmp_path / "none.yaml")}})
    with pytest.raises(HalConfigurationError, match=r"bus file: .*none\.yaml: file not found"):
        CanBackend.from_rig(missing)
