"""Config overlays: dotted keys, merging, overlay files accepted wherever a rig file is."""

from __future__ import annotations

from pathlib import Path

import pytest

from ppcdm_ctrl.cli.main import EXIT_BAD_INPUT, EXIT_OK, main
from ppcdm_ctrl.model.config_loader import ConfigError
from ppcdm_ctrl.model.overlay import deep_merge, nest, set_paths, write_overlay
from ppcdm_ctrl.model.params import load_rig

RIG = Path(__file__).resolve().parents[3] / "config" / "rig.yaml"


def test_nest_and_merge_keep_untouched_keys():
    over = nest({"controller.hold.stiffness_n_m": 900.0, "controller.rate_hz": 100.0})
    assert over == {"controller": {"hold": {"stiffness_n_m": 900.0}, "rate_hz": 100.0}}
    base = {"controller": {"hold": {"stiffness_n_m": 1.0, "damping_n_s_m": 2.0}}, "name": "x"}
    merged = deep_merge(base, over)
    assert merged["controller"]["hold"] == {"stiffness_n_m": 900.0, "damping_n_s_m": 2.0}
    assert merged["name"] == "x"
    assert base["controller"]["hold"]["stiffness_n_m"] == 1.0  # the base is not changed


def test_set_paths_refuses_a_path_through_a_value():
    with pytest.raises(ConfigError, match=r"name is a value"):
        set_paths({"name": "rig"}, {"name.first": 1}, "here")


def test_written_overlay_loads_with_the_change(tmp_path):
    path = tmp_path / "sub" / "best.yaml"
    path.parent.mkdir()
    write_overlay(path, RIG, {"controller.hold.stiffness_n_m": 777.0}, "from a test")
    assert path.read_text().startswith("# from a test\n")
    rig = load_rig(path)
    assert rig.controller.hold.stiffness_n_m == 777.0
    assert rig.controller.hold.damping_n_s_m == load_rig(RIG).controller.hold.damping_n_s_m
    assert main(["check-config", str(path)]) == EXIT_OK


def test_bad_overlays_are_reported_with_their_file(tmp_path, capsys):
    unknown_key = tmp_path / "bad-key.yaml"
    unknown_key.write_text(
        f"kind: overlay\nbase: {RIG}\nset: {{controller: {{hold: {{stiff: 1}}}}}}\n"
    )
    out_of_range = tmp_path / "bad-value.yaml"
    out_of_range.write_text(f"kind: overlay\nbase: {RIG}\nset: {{controller: {{rate_hz: -5}}}}\n")
    no_base = tmp_path / "no-base.yaml"
    no_base.write_text("kind: overlay\nset: {}\n")
    missing_base = tmp_path / "missing-base.yaml"
    missing_base.write_text("kind: overlay\nbase: nowhere.yaml\n")
    loop = tmp_path / "loop.yaml"
    loop.write_text("kind: overlay\nbase: loop.yaml\n")
    files = [unknown_key, out_of_range, no_base, missing_base, loop]
    assert main(["check-config", *map(str, files)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert f"{unknown_key}: controller.hold.stiff: unknown key" in err
    assert f"{out_of_range}: controller.rate_hz: value -5" in err
    assert f"{no_base}: base: required" in err
    assert "nowhere.yaml: file not found" in err
    assert "overlays deep" in err
