"""Config files: every kind of bad input becomes a ConfigError (library) or exit 2 (CLI) whose
message names the file, the key's path, the value and what is allowed; never a traceback.
The shipped files validate, and config/rig.yaml spells out exactly the defaults of ``Rig()``."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pydantic
import pytest
import yaml

from ppcdm_ctrl.cli.main import EXIT_BAD_INPUT, EXIT_OK, main
from ppcdm_ctrl.model.config_loader import ConfigError
from ppcdm_ctrl.model.params import Rig, load_rig
from ppcdm_ctrl.model.shipped import default_rig_file
from sim_plant.scenario import load_scenario

REPO = Path(__file__).resolve().parents[3]
CONFIG = REPO / "config"
RIG_FILE = CONFIG / "rig.yaml"
SCENARIO_FILES = sorted((CONFIG / "scenarios").glob("*.yaml"))

# (id, kind, YAML text, fragments the message must contain besides the file name).
# "kind" picks the loader: load_rig or load_scenario.
BAD_INPUTS: list[tuple[str, str, str, list[str]]] = [
    (
        "unknown-top-level-key",
        "rig",
        "kind: rig\nbogus: 1\n",
        ["bogus: unknown key", "allowed keys here:", "crane", "payload", "sensors", "winch"],
    ),
    (
        "unknown-nested-key",
        "rig",
        "kind: rig\ncrane:\n  boom_lenght_m: 1.2\n",
        ["crane.boom_lenght_m: unknown key", "allowed keys here:", "boom_length_m", "luff_deg"],
    ),
    (
        "unknown-key-two-levels-down",
        "rig",
        "kind: rig\nsensors:\n  swing_angle: {nois_std: 0.1}\n",
        [
            "sensors.swing_angle.nois_std: unknown key",
            "allowed keys here: delay_s, noise_std, rate_hz, resolution",
        ],
    ),
    (
        "string-for-float",
        "rig",
        'kind: rig\ncrane:\n  boom_length_m: "1.2"\n',
        ["crane.boom_length_m", "'1.2'", "valid number"],
    ),
    (
        "bool-for-float",
        "rig",
        "kind: rig\npayload:\n  mass_kg: true\n",
        ["payload.mass_kg", "True", "valid number"],
    ),
    (
        "float-for-int",
        "rig",
        "kind: rig\nwinch:\n  encoder_counts_per_rev: 4096.5\n",
        ["winch.encoder_counts_per_rev", "4096.5", "valid integer"],
    ),
    (
        "whole-float-for-int",
        "rig",
        "kind: rig\nwinch:\n  encoder_counts_per_rev: 4096.0\n",
        ["winch.encoder_counts_per_rev", "4096.0", "valid integer"],
    ),
    (
        "above-upper-bound",
        "rig",
        "kind: rig\ncrane:\n  luff_deg: 90\n",
        ["crane.luff_deg", "90", "less than or equal to 85"],
    ),
    (
        "at-exclusive-lower-bound",
        "rig",
        "kind: rig\npayload:\n  mass_kg: 0\n",
        ["payload.mass_kg", "value 0 ", "greater than 0"],
    ),
    (
        "below-lower-bound",
        "rig",
        "kind: rig\npayload:\n  hoist_length_m: 0.01\n",
        ["payload.hoist_length_m", "0.01", "greater than 0.05"],
    ),
    (
        "yaml-syntax-error",
        "rig",
        "kind: rig\ncrane:\n  luff_deg: 60\n slew_deg: 2\n",
        ["YAML syntax error", "line 4"],
    ),
    (
        "yaml-unclosed-flow-mapping",
        "rig",
        "kind: rig\ncrane: {luff_deg: 1\nname: x\n",
        ["YAML syntax error", "line 3"],
    ),
    (
        "yaml-tab-indent",
        "rig",
        "kind: rig\n\tcrane: 1\n",
        ["YAML syntax error", "line 2", "tab character"],  # libyaml's words
    ),
    (
        "top-level-list",
        "rig",
        "- kind: rig\n- name: x\n",
        ["top level must be a mapping", "got list"],
    ),
    (
        "top-level-scalar",
        "rig",
        "just a string\n",
        ["top level must be a mapping", "got str"],
    ),
    (
        "scenario-in-rig-slot",
        "rig",
        "kind: scenario\nname: x\n",
        ["kind: value 'scenario' is not allowed", "'rig'"],
    ),
    (
        "rig-in-scenario-slot",
        "scenario",
        "kind: rig\n",
        ["kind: value 'rig' is not allowed", "'scenario'"],
    ),
    (
        "metrics-window-empty",
        "scenario",
        "kind: scenario\nname: x\nduration_s: 5\nmetrics_from_s: 5\n",
        ["metrics_from_s: value 5.0", "below duration_s (5.0)"],
    ),
    (
        "metrics-window-negative",
        "scenario",
        "kind: scenario\nname: x\nduration_s: 5\nmetrics_from_s: 7.5\n",
        ["metrics_from_s: value 7.5", "below duration_s (5.0)"],
    ),
    (
        "bad-literal-in-list-item",
        "scenario",
        "kind: scenario\nname: x\nfaults:\n  - {sensor: load_cell, kind: explode, start_s: 1}\n",
        ["faults[0].kind", "'explode'", "'dropout', 'freeze' or 'spike'"],
    ),
    (
        "bad-item-second-in-list",
        "scenario",
        "kind: scenario\nname: x\nfaults:\n"
        "  - {sensor: load_cell, kind: spike, start_s: 1}\n"
        "  - {sensor: sonar, kind: freeze, start_s: 2}\n",
        ["faults[1].sensor", "'sonar'", "'swing_angle'", "'winch_encoder'"],
    ),
    (
        "unknown-key-in-list-item",
        "scenario",
        "kind: scenario\nname: x\nfaults:\n"
        "  - {sensor: load_cell, kind: spike, start_s: 1, wat: 2}\n",
        ["faults[0].wat: unknown key", "allowed keys here:", "magnitude", "sensor", "start_s"],
    ),
    (
        "missing-key-in-list-item",
        "scenario",
        "kind: scenario\nname: x\nfaults:\n  - {sensor: load_cell, kind: spike}\n",
        ["faults[0].start_s: required key is missing"],
    ),
    (
        "out-of-range-in-nested-list",
        "scenario",
        "kind: scenario\nname: x\ncrane_motion:\n  hoist:\n"
        "    - {start_s: 1, duration_s: 0.01, delta: 0.1}\n",
        ["crane_motion.hoist[0].duration_s", "0.01", "greater than 0.05"],
    ),
    (
        "missing-required-key",
        "scenario",
        "kind: scenario\nduration_s: 5\n",
        ["name: required key is missing"],
    ),
    (
        "unknown-ship-model",
        "scenario",
        "kind: scenario\nname: x\nship: {model: boat}\n",
        ["ship", "'boat'", "'still'", "'regular'", "'waves'", "'regular-waves'"],
    ),
    (
        "ship-value-out-of-range",
        "scenario",
        "kind: scenario\nname: x\nship: {model: waves, sea_state: 4}\n",
        ["sea_state", "value 4 ", "less than or equal to 3"],
    ),
    (
        "scenario-string-for-float",
        "scenario",
        "kind: scenario\nname: x\nduration_s: ten\n",
        ["duration_s", "'ten'", "valid number"],
    ),
    (
        "scenario-float-for-int",
        "scenario",
        "kind: scenario\nname: x\nseed: 1.5\n",
        ["seed", "1.5", "valid integer"],
    ),
]
BAD_IDS = [case[0] for case in BAD_INPUTS]
# Valid files of the other kind: bad for load_rig/load_scenario, fine for check-config.
WRONG_SLOT = ("scenario-in-rig-slot", "rig-in-scenario-slot")
# Bad as the SCENARIO argument of `ppcdm sim` / bad as its --rig file.
BAD_SCENARIO_FILES = [
    c
    for c in BAD_INPUTS
    if (c[1] == "scenario" and c[0] not in WRONG_SLOT) or c[0].startswith(("yaml-", "top-level-"))
]
BAD_RIG_FILES = [c for c in BAD_INPUTS if c[1] == "rig"]
BAD_FOR_CHECK_CONFIG = [c for c in BAD_INPUTS if c[0] not in WRONG_SLOT]


def _write(tmp_path: Path, case_id: str, text: str) -> Path:
    path = tmp_path / f"{case_id}.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def _load(kind: str, path: Path) -> object:
    return load_rig(path) if kind == "rig" else load_scenario(path)


def _config_error(kind: str, path: Path) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        _load(kind, path)
    return info.value


def _cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


# --- the library: load_rig / load_scenario -------------------------------------------------


@pytest.mark.parametrize(("case_id", "kind", "text", "fragments"), BAD_INPUTS, ids=BAD_IDS)
def test_loader_raises_config_error_naming_file_key_value_allowed(
    tmp_path: Path, case_id: str, kind: str, text: str, fragments: list[str]
) -> None:
    path = _write(tmp_path, case_id, text)
    exc = _config_error(kind, path)
    msg = str(exc)
    assert exc.path == str(path)
    assert exc.problems
    # Every line of the message is prefixed with the file.
    assert all(line.startswith(f"{path}: ") for line in msg.splitlines())
    for fragment in fragments:
        assert fragment in msg, f"{fragment!r} not in {msg!r}"


def test_unknown_nested_key_lists_exactly_the_keys_of_its_section(tmp_path: Path) -> None:
    path = _write(tmp_path, "typo", "kind: rig\ncrane:\n  boom_lenght_m: 1.2\n")
    msg = str(_config_error("rig", path))
    allowed = msg.split("allowed keys here: ", 1)[1].strip().split(", ")
    from ppcdm_ctrl.model.params import CraneGeometry

    assert allowed == sorted(CraneGeometry.model_fields)


def test_every_problem_in_a_file_is_reported_once(tmp_path: Path) -> None:
    text = "kind: rig\ncrane:\n  luff_deg: 90\n  boom_lenght_m: 1\npayload:\n  mass_kg: -1\n"
    exc = _config_error("rig", _write(tmp_path, "three", text))
    assert len(exc.problems) == 3
    msg = str(exc)
    for key in ("crane.luff_deg", "crane.boom_lenght_m", "payload.mass_kg"):
        assert msg.count(key) == 1


def test_missing_file_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "no-such-rig.yaml"
    exc = _config_error("rig", path)
    assert str(exc) == f"{path}: file not found"
    exc = _config_error("scenario", tmp_path / "no-such-scenario.yaml")
    assert str(exc) == f"{tmp_path / 'no-such-scenario.yaml'}: file not found"


def test_directory_instead_of_file(tmp_path: Path) -> None:
    exc = _config_error("rig", tmp_path)
    assert str(exc).startswith(f"{tmp_path}: is a directory, not a file")


def test_unknown_scenario_name_lists_the_standard_names() -> None:
    with pytest.raises(ConfigError) as info:
        load_scenario("no-such-scenario")
    msg = str(info.value)
    assert msg.startswith("no-such-scenario: no such scenario; standard scenarios: ")
    for path in SCENARIO_FILES:
        assert path.stem in msg


def test_empty_rig_file_is_refused_for_the_daemon(tmp_path: Path) -> None:
    """All defaults is the offline software rig (sim-direct, no plant): ``ppcdm run`` cannot
    start with it (it died with a TypeError in the backend factory), so load_rig refuses it."""
    path = _write(tmp_path, "empty", "")
    exc = _config_error("rig", path)
    assert exc.problems == [
        "hal.backend: value 'sim-direct' needs a plant section (plant.scenario: the emulated "
        "rig the daemon runs in its own process); the rig's drives need 'can'"
    ]


def test_loaded_rig_is_frozen() -> None:
    """A good file loads into a frozen model: a reload builds new objects, never edits."""
    rig = load_rig(RIG_FILE)
    with pytest.raises(pydantic.ValidationError, match="frozen"):
        rig.crane.luff_deg = 10.0  # type: ignore[misc]


# --- the same bad inputs through the command line ------------------------------------------


@pytest.mark.parametrize(
    ("case_id", "kind", "text", "fragments"),
    BAD_FOR_CHECK_CONFIG,
    ids=[c[0] for c in BAD_FOR_CHECK_CONFIG],
)
def test_check_config_exits_2_with_the_message(
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
    case_id: str,
    kind: str,
    text: str,
    fragments: list[str],
) -> None:
    path = _write(tmp_path, case_id, text)
    rc, out, err = _cli(capsys, "check-config", str(path))
    assert rc == EXIT_BAD_INPUT
    assert "Traceback" not in err + out
    assert str(path) in err
    assert out == ""
    for fragment in fragments:
        assert fragment in err, f"{fragment!r} not in {err!r}"


@pytest.mark.parametrize(
    ("case_id", "kind", "text", "fragments"),
    BAD_SCENARIO_FILES,
    ids=[c[0] for c in BAD_SCENARIO_FILES],
)
def test_sim_with_a_bad_scenario_file_exits_2(
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
    case_id: str,
    kind: str,
    text: str,
    fragments: list[str],
) -> None:
    path = _write(tmp_path, case_id, text)
    rc, out, err = _cli(capsys, "sim", str(path), "--json")
    assert rc == EXIT_BAD_INPUT
    assert "Traceback" not in err + out
    assert out == ""
    assert str(path) in err
    for fragment in fragments:
        assert fragment in err, f"{fragment!r} not in {err!r}"


@pytest.mark.parametrize(
    ("case_id", "kind", "text", "fragments"), BAD_RIG_FILES, ids=[c[0] for c in BAD_RIG_FILES]
)
def test_sim_with_a_bad_rig_file_exits_2(
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
    case_id: str,
    kind: str,
    text: str,
    fragments: list[str],
) -> None:
    path = _write(tmp_path, case_id, text)
    rc, out, err = _cli(capsys, "sim", "free-swing", "--duration", "0.1", "--rig", str(path))
    assert rc == EXIT_BAD_INPUT
    assert "Traceback" not in err + out
    assert str(path) in err
    for fragment in fragments:
        assert fragment in err, f"{fragment!r} not in {err!r}"


def test_check_config_missing_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "missing.yaml"
    rc, out, err = _cli(capsys, "check-config", str(path))
    assert rc == EXIT_BAD_INPUT
    assert out == ""
    assert err.strip() == f"{path}: file not found"
    assert "Traceback" not in err


def test_sim_missing_rig_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "missing-rig.yaml"
    rc, out, err = _cli(capsys, "sim", "free-swing", "--duration", "0.1", "--rig", str(path))
    assert rc == EXIT_BAD_INPUT
    assert err.strip() == f"{path}: file not found"
    assert out == ""


def test_sim_missing_scenario_path(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "missing-scenario.yaml"
    rc, _, err = _cli(capsys, "sim", str(path))
    assert rc == EXIT_BAD_INPUT
    assert err.strip() == f"{path}: file not found"


def test_check_config_wrong_kind(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = _write(tmp_path, "rog", "kind: rog\n")
    rc, _, err = _cli(capsys, "check-config", str(path))
    assert rc == EXIT_BAD_INPUT
    assert (
        err.strip()
        == f"{path}: kind: value 'rog' is not allowed: use 'rig', 'overlay', 'bus' or 'scenario'"
    )


def test_check_config_file_without_kind(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    # check-config needs an explicit kind (load_rig/load_scenario default it). The message today
    # reads "kind: required key is missing: use 'rig', 'overlay', 'bus' or 'scenario'".
    path = _write(tmp_path, "no-kind", "name: x\n")
    rc, _, err = _cli(capsys, "check-config", str(path))
    assert rc == EXIT_BAD_INPUT
    assert str(path) in err
    assert "kind" in err
    assert "'rig', 'overlay', 'bus' or 'scenario'" in err


def test_check_config_reports_every_file_and_fails_if_any_is_bad(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    bad1 = _write(tmp_path, "bad1", "kind: rig\ncrane:\n  luff_deg: 90\n")
    bad2 = _write(tmp_path, "bad2", "kind: scenario\nname: x\nseed: -1\n")
    rc, out, err = _cli(capsys, "check-config", str(bad1), str(RIG_FILE), str(bad2))
    assert rc == EXIT_BAD_INPUT
    assert out.strip() == f"{RIG_FILE}: ok (rig)"
    assert f"{bad1}: crane.luff_deg" in err
    assert f"{bad2}: seed: value -1 is not allowed" in err
    assert "greater than or equal to 0" in err


def test_check_config_without_a_file_checks_the_shipped_default_rig(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["check-config"]) == 0
    assert capsys.readouterr().out.strip() == f"{default_rig_file()}: ok (rig)"


def test_check_config_as_a_real_process_prints_no_traceback(tmp_path: Path) -> None:
    path = _write(tmp_path, "typo", "kind: rig\ncrane:\n  boom_lenght_m: 1.2\n")
    proc = subprocess.run(
        [sys.executable, "-m", "ppcdm_ctrl.cli", "check-config", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=REPO,
    )
    assert proc.returncode == EXIT_BAD_INPUT
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""
    assert proc.stderr.startswith(f"{path}: crane.boom_lenght_m: unknown key; allowed keys here:")


# --- the shipped files ---------------------------------------------------------------------


def test_shipped_config_validates(capsys: pytest.CaptureFixture[str]) -> None:
    files = [str(RIG_FILE), *(str(p) for p in SCENARIO_FILES)]
    rc, out, err = _cli(capsys, "check-config", *files)
    assert rc == EXIT_OK, err
    assert err == ""
    lines = out.splitlines()
    assert lines == [f"{RIG_FILE}: ok (rig)"] + [f"{p}: ok (scenario)" for p in SCENARIO_FILES]


def test_ten_standard_scenarios_are_shipped() -> None:
    assert [p.stem for p in SCENARIO_FILES] == sorted(
        [
            "table4-5deg",
            "table4-10deg",
            "sea-state-1",
            "sea-state-2",
            "sea-state-3",
            "regular-waves",
            "regular-sway",
            "push",
            "free-swing",
            "hoist-and-slew",
        ]
    )


@pytest.mark.parametrize("path", SCENARIO_FILES, ids=lambda p: p.stem)
def test_scenario_file_name_matches_its_name(path: Path) -> None:
    assert load_scenario(path).name == path.stem
    assert load_scenario(path.stem) == load_scenario(path)


def _key_paths(d: dict, prefix: str = "") -> set[str]:
    out: set[str] = set()
    for key, value in d.items():
        out.add(prefix + key)
        if isinstance(value, dict):
            out |= _key_paths(value, f"{prefix}{key}.")
    return out


def test_rig_yaml_documents_the_real_defaults() -> None:
    from_file = load_rig(RIG_FILE).model_dump()
    defaults = Rig().model_dump()
    # Only the report label differs, and the HAL: the rig's drives on SocketCAN, where the
    # defaults are the offline software rig's.
    assert from_file.pop("name") != defaults.pop("name")
    assert from_file.pop("hal") == {
        **defaults.pop("hal"),
        "backend": "can",
        "bus": {
            "interface": "socketcan",
            "channel": "can0",
            "bitrate": 1_000_000,
            "port": 43113,
            "options": {},
        },
    }
    assert from_file == defaults


def test_rig_yaml_spells_out_every_key() -> None:
    written = yaml.safe_load(RIG_FILE.read_text(encoding="utf-8"))
    declared = _key_paths(Rig().model_dump())
    assert sorted(declared - _key_paths(written)) == [], "keys of Rig() missing from rig.yaml"
    assert sorted(_key_paths(written) - declared) == [], "keys in rig.yaml that Rig() lacks"


# --- known gaps (strict xfail: they flip to failures when fixed, then drop the mark) --------


def test_non_utf8_file_is_a_config_error(tmp_path: Path) -> None:
    path = tmp_path / "latin1.yaml"
    path.write_bytes(b"\xff\xfekind: rig\nname: caf\xe9\n")
    with pytest.raises(ConfigError):
        load_rig(path)


def test_check_config_non_utf8_file_exits_2(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    path = tmp_path / "latin1.yaml"
    path.write_bytes(b"\xff\xfekind: rig\n")
    rc, _, err = _cli(capsys, "check-config", str(path))
    assert rc == EXIT_BAD_INPUT
    assert str(path) in err


def test_unknown_key_under_ship_lists_allowed_keys(tmp_path: Path) -> None:
    path = _write(
        tmp_path, "ship-typo", "kind: scenario\nname: x\nship: {model: waves, sea_stat: 2}\n"
    )
    msg = str(_config_error("scenario", path))
    assert "sea_stat: unknown key" in msg
    assert "allowed keys here:" in msg
    assert "sea_state" in msg


def test_key_path_under_ship_is_the_yaml_path(tmp_path: Path) -> None:
    path = _write(
        tmp_path, "ship-range", "kind: scenario\nname: x\nship: {model: waves, sea_state: 4}\n"
    )
    assert f"{path}: ship.sea_state: value 4" in str(_config_error("scenario", path))


def test_metrics_window_error_names_the_key(tmp_path: Path) -> None:
    text = "kind: scenario\nname: x\nduration_s: 5\nmetrics_from_s: 5\n"
    msg = str(_config_error("scenario", _write(tmp_path, "window", text)))
    assert f"{tmp_path / 'window.yaml'}: metrics_from_s: value 5" in msg
    assert "'kind': 'scenario'" not in msg


def test_a_cable_model_the_tension_predictor_cannot_step_is_refused_by_check_config(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """The schema, not the controller's constructor, refuses it: check-config exits 2 naming
    the keys, and with the predictor off the same cable model is accepted."""
    data = yaml.safe_load(RIG_FILE.read_text())
    data["cable"]["axial_stiffness_n"] = 1.0e9
    path = tmp_path / "stiff.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["check-config", str(path)]) == EXIT_BAD_INPUT
    err = capsys.readouterr()
    assert "cable.axial_stiffness_n" in err.out + err.err
    data["controller"]["tension_loop"]["predictive"] = False
    path.write_text(yaml.safe_dump(data))
    assert main(["check-config", str(path)]) == EXIT_OK
