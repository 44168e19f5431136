"""The lifting cable as a unilateral elastic rope (``payload.lift_cable.model: elastic``) and the
slack events both models report (sim_plant/payload.py, sim_plant/metrics.py, ``ppcdm sim``)."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
import pytest
import yaml

from ppcdm_ctrl.cli.main import main
from ppcdm_ctrl.model.params import LiftCable, Payload, Rig
from sim_plant.run import run_scenario
from sim_plant.scenario import Scenario

RIG_FILE = Path(__file__).resolve().parents[2] / "config" / "rig.yaml"
EA_N = 2.0e5  # a softer rope than the default: the stretch is easy to see


def _rig(model: Literal["rigid", "elastic"] = "elastic") -> Rig:
    lift = LiftCable(model=model, axial_stiffness_n=EA_N, damping_n_s_m=200.0)
    return Rig(payload=Payload(lift_cable=lift))


def _lowering_too_fast() -> Scenario:
    """The hoist pays out 0.5 m in 0.3 s: a cycloid's peak acceleration 2π·0.5/0.3² = 35 m/s²,
    beyond g, so a rope cannot keep the payload on it."""
    return Scenario.model_validate(
        {
            "name": "drop",
            "duration_s": 1.5,
            "crane_motion": {"hoist": [{"start_s": 0.5, "duration_s": 0.3, "delta": 0.5}]},
        }
    )


def test_a_hanging_payload_stretches_the_rope_by_its_weight() -> None:
    rig = _rig()
    sc = Scenario.model_validate({"name": "hang", "duration_s": 0.5})
    res = run_scenario(rig, sc)
    t_lift = res.column("T_lift_N")
    assert t_lift == pytest.approx(rig.weight_n, rel=1e-3)
    # constraint_m is |r| - H: the rope's stretch, m g H / EA
    stretch = rig.weight_n * rig.payload.hoist_length_m / EA_N
    assert res.column("constraint_m") == pytest.approx(stretch, rel=1e-3)
    assert res.metrics["lift_slack_events"] == 0
    assert res.metrics["lifting_cable_slack"] is False


def test_the_rope_goes_slack_when_the_hoist_outruns_free_fall_and_it_is_reported() -> None:
    res = run_scenario(_rig(), _lowering_too_fast())
    t_lift = res.column("T_lift_N")
    assert np.min(t_lift) == 0.0  # a rope never pushes
    m = res.metrics
    assert m["lifting_cable_slack"] is True
    assert m["lift_slack_events"] >= 1
    first = m["lift_slack_times_s"][0]
    assert 0.5 < first < 0.8  # during the move's first half, when H'' > g
    assert m["lift_slack_s"] > 0.01
    # while slack, the payload falls freely: z'' = -g (no cable pulls; none attached)
    t = res.column("t_s")
    k = int(np.argmax(t >= first + 0.005))
    assert t_lift[k] == 0.0
    z = res.column("z_deck_m")
    dt = t[1] - t[0]
    acc = (z[k + 1] - 2 * z[k] + z[k - 1]) / dt**2
    assert acc == pytest.approx(-9.81, rel=1e-3)


def test_the_rigid_rod_reports_the_same_event_as_pushing() -> None:
    res = run_scenario(_rig("rigid"), _lowering_too_fast())
    assert float(np.min(res.column("T_lift_N"))) < 0.0  # the rod pushes the payload down
    assert res.metrics["lift_slack_events"] >= 1
    assert 0.5 < res.metrics["lift_slack_times_s"][0] < 0.8


def test_the_rope_rebounds_taut_and_counts_each_event() -> None:
    """After the drop the rope snaps taut again (a snatch load above the weight) and the
    payload bounces; every taut-to-slack step is one event."""
    res = run_scenario(_rig(), _lowering_too_fast())
    slack = res.column("T_lift_N") <= 0.0
    onsets = int(np.count_nonzero(slack[1:] & ~slack[:-1]))
    assert res.metrics["lift_slack_events"] == onsets >= 1
    assert float(np.max(res.column("T_lift_N"))) > 9.81 * 20.0  # the snatch when it catches


def test_ppcdm_sim_prints_the_slack_events(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    doc = yaml.safe_load(RIG_FILE.read_text())
    doc["payload"]["lift_cable"] = {"model": "elastic"}
    rig_file = tmp_path / "rig.yaml"
    rig_file.write_text(yaml.safe_dump(doc, sort_keys=False))
    sc_file = tmp_path / "drop.yaml"
    sc_file.write_text(yaml.safe_dump(_lowering_too_fast().model_dump(mode="json")))
    code = main(["sim", str(sc_file), "--rig", str(rig_file), "--controller", "none"])
    out = capsys.readouterr().out
    assert code == 0
    assert "[none] SLACK: the lifting cable went slack" in out
    assert "lift slack events" in out
