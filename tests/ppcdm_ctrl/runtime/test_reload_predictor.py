"""A reload the tension predictor could not run (ppcdm_ctrl/runtime/reload.py): refused off the
loop, naming the file and the keys, instead of raising in apply_tuning between two ticks."""

from __future__ import annotations

from pathlib import Path

import yaml

from ppcdm_ctrl.model.params import Rig, load_rig
from ppcdm_ctrl.runtime.reload import Reloader

RIG = load_rig(Path(__file__).resolve().parents[3] / "config" / "rig.yaml")


def _rig(predictive: bool) -> Rig:
    c = RIG.controller
    tl = c.tension_loop.model_copy(update={"predictive": predictive})
    cable = RIG.cable.model_copy(update={"axial_stiffness_n": 1e9})  # too stiff to step
    return RIG.model_copy(
        update={"controller": c.model_copy(update={"tension_loop": tl}), "cable": cable}
    )


def test_turning_the_predictor_on_for_an_unsteppable_cable_model_is_refused(tmp_path) -> None:
    running = _rig(predictive=False)
    path = tmp_path / "rig.yaml"
    path.write_text(yaml.safe_dump(_rig(predictive=True).model_dump(mode="json")))
    reloader = Reloader(path, lambda: running)
    ok, message = reloader.reload_now()
    assert not ok
    assert "cable.axial_stiffness_n" in message and str(path) in message
    assert reloader.take() is None and reloader.refused == 1
    path.write_text(yaml.safe_dump(running.model_dump(mode="json")))
    assert reloader.reload_now()[0]  # the same file with the predictor off: applied
