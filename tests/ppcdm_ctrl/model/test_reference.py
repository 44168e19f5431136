"""docs/config-reference.md is generated from the models (ppcdm_ctrl.model.reference) and kept
in sync: regenerated here and compared, so a changed field fails until the file is rebuilt."""

from __future__ import annotations

import pytest
from shipped_config import REPO

from ppcdm_ctrl.model import reference
from ppcdm_ctrl.model.params import Rig

DOC = REPO / "docs/config-reference.md"


def test_the_reference_is_up_to_date() -> None:
    assert DOC.read_text(encoding="utf-8") == reference.render(), (
        f"{DOC} is out of date with the models: python -m ppcdm_ctrl.model.reference {DOC}"
    )


def test_check_mode_says_when_the_file_is_stale(tmp_path, capsys) -> None:
    stale = tmp_path / "ref.md"
    stale.write_text(reference.render().replace("label for reports", "old text"))
    assert reference.main(["--check", str(stale)]) == 1
    assert "out of date" in capsys.readouterr().out
    stale.write_text(reference.render())
    assert reference.main(["--check", str(stale)]) == 0


def test_every_key_of_the_rig_is_a_row() -> None:
    text = reference.render()

    def keys(model, prefix=""):
        for name, info in model.model_fields.items():
            sub = reference._section_model(info.annotation)
            if sub is None:
                yield prefix + name
            else:
                yield from keys(sub, f"{prefix}{name}.")

    missing = [k for k in keys(Rig) if f"| `{k}` |" not in text]
    assert missing == []


def test_a_row_carries_type_default_unit_range_and_description() -> None:
    text = reference.render()
    row = "| `hal.heartbeat_timeout_s` | float | 0.35 | s | ≥ 0.25, ≤ 2 | a drive silent this long"
    assert row in text
    # a nested section's default is its parent's (the factory's 0.05), not the class's 0
    assert "| `sensors.swing_angle.noise_std` | float | 0.05 |" in text
    assert "| `controller.hold.stiffness_n_m` | float | 600 | N/m |" in text


@pytest.mark.parametrize(
    ("name", "unit"),
    [("max_ship_rate_deg_s", "deg/s"), ("viscous_friction_n_m_s", "N·m·s"), ("rotate_mb", "MB")],
)
def test_units_come_from_the_name_suffix(name: str, unit: str) -> None:
    assert reference.unit_of(f"x.{name}") == unit


def test_an_override_for_a_key_that_does_not_exist_is_refused(monkeypatch) -> None:
    monkeypatch.setitem(reference.UNIT_OVERRIDES, "controller.hold.stiffnes_n_m", "N/m")
    with pytest.raises(ValueError, match="stiffnes_n_m"):
        reference.render()


def test_a_field_description_reaches_the_reference(monkeypatch) -> None:
    """The table is the model's: a changed description shows (so a stale file would fail)."""
    field = Rig.model_fields["name"]
    monkeypatch.setattr(field, "description", "a new description")
    assert "| `name` | text | `rig` |  | non-empty | a new description |" in reference.render()


def test_the_bus_file_is_in_the_reference_with_its_lists_and_mappings() -> None:
    text = reference.render()
    assert "## Bus file" in text
    assert "### `nodes.<name>` (a mapping: one entry per name)" in text
    assert "| `nodes` | mapping of text to section | *required* |  | 1..127 entries |" in text
    assert (
        "| `nodes.<name>.tpdos[].objects` | list of section | *required* |  | 1..8 entries |"
        in (text)
    )
    # the bus file's integers may be written in hex: their bounds say both
    assert "| `nodes.<name>.tpdos[].objects[].index` | int | *required* |  | ≥ 4096 (0x1000)" in (
        text
    )
    # a required section is not "optional"
    assert "### `nodes.<name>.identity`\n" in text
