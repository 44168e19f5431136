"""The closed loop through the bus against two different rigs: the shipped scale rig
(config/bus/scale_rig.yaml) and the second rig (tests/data/second_rig/bus.yaml: vendor drives
from the Pilz PRBT DCF in ../shared/eds/, other node ids, PDO layouts, units, scaling, a fixed
and a written TPDO mapping). The master and the emulated devices both read the rig's bus file;
the same scenario, law and seed give the same control-quality figures on both: the swing
reductions eta (theta_x, theta_y peak-to-peak and swing space, against the open loop) within
2 %, the figures behind them within 5 % (measured below). Each run is lockstep
(ppcdm_ctrl/tools/hil.py).

Run alone: ``.venv/bin/python -m pytest -m hil -s tests/hil/test_two_rigs.py`` (``-s`` prints
the figures).
"""

from __future__ import annotations

import inspect

import pytest
from closed_loop_harness import BackendRun, check_record, metrics, run_backend
from second_rig import second_rig_bus
from shipped_config import make_scenario

from hal.canopen.backend import CanBackend
from ppcdm_ctrl.control.supervisor import State
from ppcdm_ctrl.model.params import Rig
from sim_plant.metrics import add_reductions
from sim_plant.run import run_scenario

pytestmark = pytest.mark.hil

SCENARIO, DURATION_S = "table4-5deg", 20.0
LAWS = ("hold", "acat")
# The rigs differ in what the bus adds: quantisation (the second rig counts finer angles and
# tensions, finer torque commands: 3.2 / 4.5 mN m at the drum against 9), the drum position
# every SYNC (the scale rig: every 10th) and the velocity every 5th. Measured (this test's print,
# table4-5deg 20 s, lockstep): the reductions eta differ by at most 0.02 % (hold and acat); the
# figures behind them by up to 0.04 % for acat and up to 3.4 % for hold (theta_x p-p 0.1005
# against 0.0972 deg: 3 counts of the scale rig's inclinometer; swing space 0.0618 against
# 0.0603 cm^2), whose swing is a few hundredths of a degree set by the start-up transient.
# Asserted: eta within 2 % (the control-quality figures), the figures behind it within 5 %.
ETA_TOL = 0.02
FIGURE_TOL = 0.05
ETAS = ("eta_theta_x", "eta_theta_y", "eta_space")
FIGURES = ("theta_x_pp_deg", "theta_y_pp_deg", "swing_space_cm2")


@pytest.fixture(scope="module")
def second_rig(rig: Rig, tmp_path_factory: pytest.TempPathFactory) -> Rig:
    """The shipped rig file with hal.bus_file naming the second rig's bus file."""
    if "layout" not in inspect.signature(CanBackend.from_rig).parameters:
        pytest.skip(
            "the CAN master does not read hal.bus_file yet (it still takes the scale rig's "
            "node ids and PDOs from hal/canopen/profile.py): the second rig cannot run"
        )
    try:
        bus = second_rig_bus(tmp_path_factory.mktemp("second-rig"))
    except FileNotFoundError as exc:
        pytest.skip(str(exc))
    data = rig.model_dump()
    data["hal"]["bus_file"] = str(bus)
    return Rig.model_validate(data)


@pytest.fixture(scope="module")
def runs(rig: Rig, second_rig: Rig) -> dict:
    """Each rig's run per law, computed once, and the open loop."""
    scenario = make_scenario(SCENARIO, DURATION_S)
    base = run_scenario(rig, scenario).metrics
    out: dict = {"base": base}
    for law in LAWS:
        for name, r in (("scale", rig), ("second", second_rig)):
            out[(name, law)] = run_backend("can", r, scenario, law)
    return out


def _figures(rig: Rig, run: BackendRun, base: dict) -> dict:
    m = dict(metrics(rig, run.run))
    add_reductions(base, m)
    return m


@pytest.mark.parametrize("law", LAWS)
def test_both_rigs_give_the_same_control_quality(
    runs: dict, rig: Rig, second_rig: Rig, law: str
) -> None:
    scale, second = runs[("scale", law)], runs[("second", law)]
    a = _figures(rig, scale, runs["base"])
    b = _figures(second_rig, second, runs["base"])
    for key in (*ETAS, *FIGURES):
        print(
            f"{law} {SCENARIO} {DURATION_S:g} s: {key} scale rig {a[key]:.5g}, second rig "
            f"{b[key]:.5g} ({100 * (b[key] / a[key] - 1):+.2f} %)"
        )
    for key in ETAS:
        assert b[key] == pytest.approx(a[key], rel=ETA_TOL), key
    for key in FIGURES:
        assert b[key] == pytest.approx(a[key], rel=FIGURE_TOL), key
    for h in (scale, second):
        check_record(h.run)
        assert [t.target for t in h.run.transitions] == [State.PRETENSION, State.ACTIVE]
        assert h.stats["read_errors"] == h.stats["write_errors"] == 0
        assert h.stats["malformed"] == h.stats["unknown"] == 0
        assert h.stats["emulated"]["rpdos_bad"] == 0
    # each ran on its own bus file: the second rig's node ids are not the scale rig's
    assert second.node_ids == (0x21, 0x22, 0x23, 0x31, 0x32, 0x33, 0x34)
    assert scale.node_ids == (1, 2, 3, 10, 11, 12, 13)
