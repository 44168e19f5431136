"""The emulated devices built from the second rig's bus file (tests/data/second_rig/bus.yaml:
drives from the Pilz PRBT DCF in ../shared/eds/, other node ids, PDO layouts, units and
scaling), seen from a canopen master on python-can's virtual bus. What the master reads
decodes, with the bus file's own scales, to the plant's SI values.

Bus tests are marked ``hil`` (deselected by default): ``pytest -m hil tests/sim_plant``.
"""

from __future__ import annotations

import math
import queue
import time
import uuid
from pathlib import Path

import can
import canopen
import pytest
from second_rig import second_rig_bus

from hal.canopen import profile as p
from hal.canopen.bus_layout import BusLayout, CompiledPdo, NodeLayout, load_bus_layout
from ppcdm_ctrl.model.params import Rig
from sim_plant.devices import EmulatedRig
from sim_plant.devices.drive import OPERATION_ENABLED
from sim_plant.payload import DRIVE_TORQUE, PP_DRIVE_MODE
from sim_plant.scenario import Scenario

PERIOD_S = 0.005
ABORT_READ_ONLY = 0x06010002  # CiA 301: attempt to write a read-only object
DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def layout(tmp_path_factory: pytest.TempPathFactory) -> BusLayout:
    try:
        path = second_rig_bus(tmp_path_factory.mktemp("second-rig"))
    except FileNotFoundError as exc:
        pytest.skip(str(exc))
    return load_bus_layout(path)


def test_the_second_rig_differs_from_the_scale_rig(layout: BusLayout) -> None:
    scale = load_bus_layout(Path(__file__).resolve().parents[2] / "config/bus/scale_rig.yaml")
    assert set(layout.node_ids).isdisjoint(scale.node_ids)
    a, _, c = layout.drives
    assert [pdo.write_mapping for pdo in a.tpdos] == [True, True]
    assert [pdo.write_mapping for pdo in c.tpdos] == [False]
    vel = a.signals["velocity"].entry.scaling
    assert vel is not None and (vel.unit, vel.gear_ratio) == ("rpm", 10)
    assert 0x2000 in a.od and 0x200E in a.od  # the vendor's manufacturer objects
    assert a.signals["position"].pdo.signals != scale.drives[0].signals["position"].pdo.signals


def _write_pdo(node: canopen.RemoteNode, pdo: CompiledPdo) -> None:
    """The CiA 301 procedure a master follows (invalid, count 0, entries, count, type, valid)."""
    down = node.sdo.download
    down(pdo.comm_index, 1, (pdo.cob_id | 1 << 31).to_bytes(4, "little"))
    down(pdo.mapping_index, 0, b"\x00")
    for k, entry in enumerate(pdo.mapping_entries(), start=1):
        down(pdo.mapping_index, k, entry.to_bytes(4, "little"))
    down(pdo.mapping_index, 0, bytes([len(pdo.entries)]))
    down(pdo.comm_index, 2, bytes([pdo.transmission]))
    down(pdo.comm_index, 1, pdo.cob_id.to_bytes(4, "little"))


class Bench:
    """A master with RemoteNodes of the second rig's devices, set up as the bus file says."""

    def __init__(self, layout: BusLayout) -> None:
        self.layout = layout
        channel = f"ppcdm-test-{uuid.uuid4().hex}"
        self.master = canopen.Network()
        self.master.NOTIFIER_CYCLE = 0.05
        self.master.connect(interface="virtual", channel=channel, receive_own_messages=False)
        self.frames: dict[int, queue.Queue] = {}
        for n in layout.nodes:
            for pdo in n.tpdos:
                self.frames[pdo.cob_id] = queue.Queue()
                self.master.subscribe(pdo.cob_id, self._on)
        self.nodes = {}
        for n in layout.nodes:
            node = canopen.RemoteNode(n.node_id, str(n.eds_path))
            node.sdo.RESPONSE_TIMEOUT = 0.5
            self.nodes[n.node_id] = self.master.add_node(node)
        self.bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        scenario = Scenario(name="second-rig", duration_s=5.0)
        self.rig = EmulatedRig(self.bus, Rig(), scenario, PERIOD_S, "sync", layout=layout)

    def _on(self, can_id: int, data: bytearray, timestamp: float) -> None:
        self.frames[can_id].put(bytes(data))

    def configure(self) -> None:
        for n in self.layout.nodes:
            node = self.nodes[n.node_id]
            for pdo in n.pdos:
                if pdo.write_mapping:
                    _write_pdo(node, pdo)
            for w in n.sdo_writes:
                node.sdo.get_variable(w.index, w.sub).raw = w.value
        # per-mille torques of the rated torque the drive reports (0x6076, mN m)
        rated = {
            n.node_id: self.nodes[n.node_id].sdo[p.RATED_TORQUE].raw / 1000.0
            for n in self.layout.drives
            if n.rated_torque_from_device
        }
        self.layout = self.layout.with_rated_torques(rated)
        self.master.nmt.state = "OPERATIONAL"
        deadline = time.monotonic() + 2.0
        while not all(d.operational for d in self.rig.nodes.values()):
            assert time.monotonic() < deadline, "nodes did not become OPERATIONAL"
            time.sleep(0.002)

    def sync(self, n: int = 1) -> None:
        for _ in range(n):
            k = self.rig.answered + 1
            self.master.sync.transmit()
            assert self.rig.wait_answered(k, 1.0)
        time.sleep(0.02)

    def latest(self, pdo: CompiledPdo) -> list[float]:
        """The newest frame of *pdo*, decoded to SI with the bus file's scales."""
        q = self.frames[pdo.cob_id]
        data = None
        while True:
            try:
                data = q.get(timeout=0.3 if data is None else 0.0)
            except queue.Empty:
                break
        assert data is not None, f"no {pdo.name} from node {pdo.node_id}"
        raw = pdo.codec.unpack(data)
        return [r * s + o for r, s, o in zip(raw, pdo.scales, pdo.offsets, strict=True)]

    def send(self, drive: NodeLayout, **values: float) -> None:
        """The drive's RPDOs with signal values in SI (raw words as they are)."""
        for pdo in drive.rpdos:
            raw = []
            for e, s, o in zip(pdo.entries, pdo.scales, pdo.offsets, strict=True):
                v = values.get(e.signal, 0)
                raw.append(round((v - o) / s) if e.scaling is not None else int(v))
            self.master.send_message(pdo.cob_id, pdo.codec.pack(*raw))

    def close(self) -> None:
        self.rig.close()
        self.bus.shutdown()
        self.master.disconnect()


@pytest.fixture
def bench(layout: BusLayout):
    b = Bench(layout)
    yield b
    b.close()


@pytest.mark.hil
def test_identity_and_vendor_objects_answer_over_sdo(bench: Bench) -> None:
    for n in bench.layout.nodes:
        node = bench.nodes[n.node_id]
        assert node.sdo.upload(0x1000, 0)[:2] == n.profile.to_bytes(2, "little")
        assert node.sdo[0x1018][1].raw == n.identity.vendor_id
        assert node.sdo[0x1018][2].raw == n.identity.product_code
    a, _, c = bench.layout.drives
    assert bench.nodes[a.node_id].sdo[0x200E].raw == 6  # the PRBT's sync_timeout_factor
    assert bench.nodes[a.node_id].sdo[p.RATED_TORQUE].raw == 320
    assert bench.nodes[c.node_id].sdo[p.RATED_TORQUE].raw == 450


@pytest.mark.hil
def test_a_fixed_mapping_is_refused_and_a_writable_one_is_written(bench: Bench) -> None:
    a, _, c = bench.layout.drives
    fixed = bench.nodes[c.node_id]
    with pytest.raises(canopen.SdoAbortedError) as refused:
        fixed.sdo.download(0x1A00, 1, (0x606C0020).to_bytes(4, "little"))
    assert refused.value.code == ABORT_READ_ONLY
    with pytest.raises(canopen.SdoAbortedError) as refused:
        fixed.sdo.download(0x1A00, 0, b"\x00")
    assert refused.value.code == ABORT_READ_ONLY
    # the fixed mapping is the one the bus file checks
    count = fixed.sdo[0x1A00][0].raw
    found = [fixed.sdo[0x1A00][k].raw for k in range(1, count + 1)]
    assert found == list(c.tpdos[0].mapping_entries())
    bench.configure()  # writes winch-a's and winch-b's TPDO mappings
    node = bench.nodes[a.node_id]
    assert [node.sdo[0x1A01][k].raw for k in (0, 1)] == [1, 0x606C0020]
    assert node.sdo[0x1801][1].raw == 0x2A1
    assert node.sdo[0x1802][1].raw & (1 << 31)  # TPDO3 off (the bus file's SDO write)


@pytest.mark.hil
def test_tpdos_decode_to_the_plants_values_with_the_bus_files_scales(bench: Bench) -> None:
    bench.configure()
    bench.sync(5)  # every TPDO (winch velocity every 5th SYNC) has gone out
    plant = bench.rig.plant
    lay = bench.layout
    drum = plant.sensors["winch_encoder"].latest().values
    for d in lay.drives:
        sw, _torque, position = bench.latest(d.tpdos[0])
        assert p.cia402_state(int(sw)) == "SWITCH ON DISABLED"
        counts_per_rad = 1 / abs(d.signals["position"].scale)
        assert position == pytest.approx(drum[d.cable - 1], abs=1 / counts_per_rad)
    # velocity of winch-a in rpm at the motor: one count is 0.1 rpm at the drum
    (velocity,) = bench.latest(lay.drives[0].tpdos[1])
    l_dot = plant.state[9]
    assert velocity == pytest.approx(l_dot / Rig().winch.drum_radius_m, abs=2 * math.pi / 600)
    # the load cells: channel 1 measures cable II, 2 cable III, 3 cable I
    cells = lay.role("load_cell")
    t2, t3, t1, lift = bench.latest(cells.tpdos[0])
    truth = plant.sensors["load_cell"].latest().values
    assert [t1, t2, t3, lift] == pytest.approx(truth, abs=0.05)
    tx, ty = bench.latest(lay.role("inclinometer").tpdos[0])
    ax, ay = plant.sensors["swing_angle"].latest().values
    assert (tx, ty) == pytest.approx((ax * DEG, ay * DEG), abs=1e-5)  # theta_y's sign undone
    hoist, _, luff = bench.latest(lay.role("crane_encoder").tpdos[0])
    h, _, lf = plant.sensors["crane_encoder"].latest().values
    assert hoist == pytest.approx(h, abs=2 * math.pi * 0.05 / 4096)
    assert luff == pytest.approx(lf * DEG, abs=0.01 * DEG)


@pytest.mark.hil
@pytest.mark.parametrize("cable", [1, 3])
def test_target_torque_in_per_mille_of_the_rated_torque_reaches_the_plant(
    bench: Bench, cable: int
) -> None:
    bench.configure()
    d = bench.layout.drives[cable - 1]
    for word in (p.CW_SHUTDOWN, p.CW_SWITCH_ON, p.CW_ENABLE_OPERATION):
        bench.send(d, controlword=word, mode=p.MODE_CST)
        bench.sync()
    assert bench.rig.nodes[d.node_id].state == OPERATION_ENABLED
    bench.send(d, controlword=p.CW_ENABLE_OPERATION, mode=p.MODE_CST, target_torque=0.6)
    bench.sync()
    plant = bench.rig.plant
    i = cable - 1
    assert plant.payload_params[PP_DRIVE_MODE + i] == DRIVE_TORQUE
    # per mille of the motor's rated torque (winch-a: 0.32 N m read from 0x6076, winch-c: the
    # file's 0.45 N m, counted the other way) at the motor, times the gear ratio 10
    per_count = {1: 0.32e-3 * 10, 3: 0.45e-3 * 10}[cable]
    assert plant.command[i] == pytest.approx(round(0.6 / per_count) * per_count)
    raw = bench.nodes[d.node_id].sdo[p.TARGET_TORQUE].raw
    assert raw == round(0.6 / per_count) * (-1 if cable == 3 else 1)
    sw, torque, _ = bench.latest(d.tpdos[0])
    assert p.cia402_state(int(sw)) == OPERATION_ENABLED
    assert torque == pytest.approx(plant.command[i], abs=per_count)
