"""The law table (ppcdm_ctrl/control/laws/), built from the one list of law names
(ppcdm_ctrl.model.params.LAW_NAMES), and what takes the names from there (config validation,
ppcdm check-config, the CLI's choices, the sweeps, the controller)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from ppcdm_ctrl.cli.main import EXIT_BAD_INPUT, EXIT_OK, _controllers, main
from ppcdm_ctrl.control.laws.base import Law, LawInputs
from ppcdm_ctrl.control.laws.table import LAWS, law_by_name
from ppcdm_ctrl.model.params import LAW_NAMES, Rig

REPO = Path(__file__).resolve().parents[3]


def test_the_table_has_every_name_and_each_law_is_its_own_module() -> None:
    assert tuple(LAWS) == LAW_NAMES == ("acat", "hold", "mpc", "pretension")
    for name, law in LAWS.items():
        assert isinstance(law, Law), name
        assert law_by_name(name) is law
        assert law.force.__module__ == f"ppcdm_ctrl.control.laws.{name}"


def test_an_unknown_name_names_the_key_the_value_and_the_choices() -> None:
    with pytest.raises(ValueError, match=re.escape("controller.law: value 'pd' is not allowed")):
        law_by_name("pd")
    with pytest.raises(ValueError, match="use one of acat, hold, mpc, pretension"):
        law_by_name("pd")


def test_the_cli_offers_the_table_and_none() -> None:
    assert _controllers() == ["none", *LAWS]


def test_acat_opposes_the_swing_rate_with_the_tuning_in_force() -> None:
    rig = Rig()
    c = rig.controller
    x = LawInputs(rig.payload.mass_kg, rig.gravity_m_s2, c)

    class Est:
        rate_x_rad_s, rate_y_rad_s = 0.1, -0.2

    x.estimate = Est()  # type: ignore[assignment]
    fx, fy = LAWS["acat"].force(x)
    w = rig.payload.mass_kg * rig.gravity_m_s2
    assert (fx, fy) == pytest.approx((-c.acat.k_x_s * w * 0.1, c.acat.k_y_s * w * 0.2))
    assert fx < 0 < fy


def _rig_file(tmp_path: Path, law: str) -> Path:
    text = (REPO / "config" / "rig.yaml").read_text(encoding="utf-8")
    text, n = re.subn(r"(?m)^  law: \w+", f"  law: {law}", text)
    assert n == 1
    path = tmp_path / f"rig-{law}.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def test_check_config_refuses_an_unknown_law(capsys, tmp_path: Path) -> None:
    path = _rig_file(tmp_path, "pd")
    rc = main(["check-config", str(path)])
    out, err = capsys.readouterr()
    assert rc == EXIT_BAD_INPUT
    assert out == ""
    assert (
        f"{path}: controller.law: value 'pd' is not allowed: "
        "Input should be 'acat', 'hold', 'mpc' or 'pretension'" in err
    )


@pytest.mark.parametrize("law", LAWS)
def test_check_config_accepts_every_law_in_the_table(capsys, tmp_path: Path, law: str) -> None:
    path = _rig_file(tmp_path, law)
    assert main(["check-config", str(path)]) == EXIT_OK
    assert "ok (rig)" in capsys.readouterr().out


@pytest.mark.parametrize("law", ["pd", *LAWS])
def test_the_sweeps_take_the_names_from_the_table(tmp_path: Path, law: str) -> None:
    from ppcdm_ctrl.model.config_loader import ConfigError
    from ppcdm_ctrl.tools.sweep_plan import plan
    from ppcdm_ctrl.tools.sweep_spec import load_sweep

    rig = REPO / "config" / "rig.yaml"
    path = tmp_path / "sweep.yaml"
    path.write_text(
        f"kind: sweep\nrig: {rig}\nlaw: {law}\nparameters:\n  controller.acat.k_x_s: [1.0]\n"
        "scenarios: [table4-5deg]\nseeds: [1]\n"
        "objective: {metric: swing_space_cm2, goal: minimise, aggregate: mean}\n",
        encoding="utf-8",
    )
    sweep, rig_path = load_sweep(path)
    if law in LAWS:
        assert {t.law for t in plan(sweep, path, rig_path)} == {law}
        return
    with pytest.raises(ConfigError, match=re.escape("law: value 'pd' is not allowed: use one of")):
        plan(sweep, path, rig_path)
