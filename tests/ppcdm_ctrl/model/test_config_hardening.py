"""Config input that used to hang, crash or silently change the rig is refused with a ConfigError
naming the file (and line/key): repeated keys, non-regular files, huge files, alias bombs, deep
nesting, unbounded values in messages, non-finite numbers, configs ``ppcdm run`` cannot start."""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml

from ppcdm_ctrl.model.config_loader import ConfigError, read_yaml
from ppcdm_ctrl.model.params import Rig, load_rig, run_problems
from ppcdm_ctrl.model.safe_yaml import MAX_FILE_BYTES, MAX_NESTING, MAX_NODES, MAX_VALUE_CHARS
from sim_plant.scenario import load_scenario

REPO = Path(__file__).resolve().parents[3]
RIG_FILE = REPO / "config" / "rig.yaml"
DEMO_FILE = REPO / "config" / "demo.yaml"
FINITE = "Input should be a finite number"
HANG_GUARD_S = 60.0  # a hang detector, not a speed assertion: the refusals take milliseconds


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _refused(load: Callable[[], object]) -> ConfigError:
    """The ConfigError *load* raises, in a thread: a hang fails the test instead of the run."""
    box: dict[str, BaseException | object] = {}

    def target() -> None:
        try:
            box["result"] = load()
        except BaseException as exc:  # handed to the test thread
            box["exc"] = exc

    t = threading.Thread(target=target, daemon=True)
    t.start()
    t.join(HANG_GUARD_S)
    assert not t.is_alive(), f"still loading after {HANG_GUARD_S} s"
    exc = box.get("exc")
    assert isinstance(exc, ConfigError), f"expected a ConfigError, got {box!r}"
    return exc


def _billion_laughs() -> str:
    lines = ['a: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for i in range(1, 10):
        prev, cur = chr(ord("a") + i - 1), chr(ord("a") + i)
        lines.append(f"{cur}: &{cur} [{', '.join([f'*{prev}'] * 9)}]")
    return "kind: rig\n" + "\n".join(lines) + "\nname: *j\n"  # a validated key: it hung


# --- repeated keys ---------------------------------------------------------------------------


def test_a_second_controller_section_is_refused_with_its_line(tmp_path: Path) -> None:
    """Last-wins reset every limit to its default: ``controller: {}`` after the real one."""
    text = RIG_FILE.read_text(encoding="utf-8") + "controller: {}\n"
    path = _write(tmp_path, "rig.yaml", text)
    exc = _refused(lambda: load_rig(path))
    last_line = len(text.splitlines())
    first_line = 1 + text.splitlines().index("controller:")
    assert exc.path == str(path)
    assert exc.problems == [
        f"line {last_line}, column 1: key 'controller' given twice in one mapping (first on line "
        f"{first_line}): the second would silently replace the first"
    ]


def test_a_repeated_nested_key_is_refused(tmp_path: Path) -> None:
    text = "kind: rig\ncontroller:\n  limits:\n    t_max_n: 300\n    t_max_n: 3000\n"
    exc = _refused(lambda: load_rig(_write(tmp_path, "r.yaml", text)))
    assert "line 5, column 5: key 't_max_n' given twice" in str(exc)
    assert "first on line 4" in str(exc)


def test_keys_equal_as_values_are_repeated_keys(tmp_path: Path) -> None:
    exc = _refused(lambda: read_yaml(_write(tmp_path, "r.yaml", "{1: a, 1.0: b}\n")))
    assert "given twice" in str(exc)


def test_a_scenario_with_a_repeated_key_is_refused(tmp_path: Path) -> None:
    path = _write(tmp_path, "s.yaml", "kind: scenario\nname: x\nseed: 1\nseed: 2\n")
    assert "key 'seed' given twice" in str(_refused(lambda: load_scenario(path)))


def test_merge_keys_override_without_being_repeated_keys(tmp_path: Path) -> None:
    """``<<: *spec`` then a key of the spec: YAML's override, not a repeat."""
    text = (
        "kind: rig\nspec: &spec {noise_std: 0.05, resolution: 0.01, rate_hz: 200.0}\n"
        "sensors:\n  swing_angle: {<<: *spec, rate_hz: 400.0}\n"
    )
    data = read_yaml(_write(tmp_path, "r.yaml", text))
    assert data["sensors"]["swing_angle"] == {
        "noise_std": 0.05,
        "resolution": 0.01,
        "rate_hz": 400.0,
    }


def test_a_repeated_key_in_a_merged_mapping_is_refused(tmp_path: Path) -> None:
    text = "base: &b {x: 1, x: 2}\nuse: {<<: *b}\n"
    assert "key 'x' given twice" in str(_refused(lambda: read_yaml(_write(tmp_path, "r", text))))


# --- only regular files, at most MAX_FILE_BYTES ------------------------------------------------


def test_a_fifo_is_refused_by_name_without_blocking(tmp_path: Path) -> None:
    fifo = tmp_path / "rig.yaml"
    os.mkfifo(fifo)
    exc = _refused(lambda: load_rig(fifo))
    assert str(exc) == f"{fifo}: is a FIFO (named pipe), not a regular file: not read"


@pytest.mark.parametrize("kind", ["rig", "scenario"])
def test_dev_zero_is_refused_as_rig_or_scenario(kind: str) -> None:
    load = (lambda: load_rig("/dev/zero")) if kind == "rig" else lambda: load_scenario("/dev/zero")
    exc = _refused(load)
    assert str(exc) == "/dev/zero: is a character device, not a regular file: not read"


def test_dev_zero_is_refused_as_an_overlay_base(tmp_path: Path) -> None:
    path = _write(tmp_path, "over.yaml", "kind: overlay\nbase: /dev/zero\nset: {}\n")
    assert str(_refused(lambda: load_rig(path))).startswith("/dev/zero: is a character device")


def test_a_symlink_to_a_device_is_refused(tmp_path: Path) -> None:
    link = tmp_path / "rig.yaml"
    link.symlink_to("/dev/zero")
    assert "is a character device" in str(_refused(lambda: load_rig(link)))


def test_a_file_above_the_size_limit_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "big.yaml"
    path.write_bytes(b"#" * (MAX_FILE_BYTES + 1))
    exc = _refused(lambda: read_yaml(path))
    assert exc.problems == [
        f"is {MAX_FILE_BYTES + 1} bytes; a config file may have at most {MAX_FILE_BYTES}"
    ]


def test_a_file_at_the_size_limit_is_read(tmp_path: Path) -> None:
    path = tmp_path / "big.yaml"
    path.write_bytes(b"kind: rig\n" + b"#" * (MAX_FILE_BYTES - 10))
    assert read_yaml(path) == {"kind": "rig"}


# --- aliases and nesting -----------------------------------------------------------------------


def test_a_billion_laughs_is_refused(tmp_path: Path) -> None:
    path = _write(tmp_path, "lol.yaml", _billion_laughs())
    exc = _refused(lambda: load_rig(path))
    assert len(exc.problems) == 1
    assert f"more than {MAX_NODES} values with the aliases expanded" in exc.problems[0]
    assert exc.problems[0].startswith("line ")


def test_an_alias_to_its_own_node_is_refused(tmp_path: Path) -> None:
    path = _write(tmp_path, "loop.yaml", "kind: rig\nname: &n [1, *n]\n")
    assert "alias *n is used inside the node it names" in str(_refused(lambda: load_rig(path)))


def test_aliases_within_the_budget_are_expanded(tmp_path: Path) -> None:
    text = "a: &a [1, 2, 3]\nb: [*a, *a]\n"
    assert read_yaml(_write(tmp_path, "ok.yaml", text))["b"] == [[1, 2, 3], [1, 2, 3]]


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        # libyaml's own limit (1000) stops its look-ahead here, before the composer's
        (
            "kind: rig\nname: " + "[" * 50_000 + "]" * 50_000 + "\n",
            "YAML syntax error: line 2, column 1006: exceeded maximum nesting depth",
        ),
        (
            "".join(f"{' ' * i}k{i}:\n" for i in range(MAX_NESTING + 5)),
            f"line {MAX_NESTING}, column {MAX_NESTING}: nested more than {MAX_NESTING} levels deep",
        ),
        (
            "x: " + "[" * MAX_NESTING + "]" * MAX_NESTING + "\n",
            f"line 1, column {MAX_NESTING + 3}: nested more than {MAX_NESTING} levels deep",
        ),
    ],
    ids=["50000-flow", "block", "just-beyond"],
)
def test_deep_nesting_is_a_config_error(tmp_path: Path, text: str, problem: str) -> None:
    exc = _refused(lambda: read_yaml(_write(tmp_path, "deep.yaml", text)))
    assert exc.problems == [problem]


def test_nesting_at_the_limit_is_read(tmp_path: Path) -> None:
    depth = MAX_NESTING - 1  # the top-level mapping is one level
    text = "x: " + "[" * depth + "]" * depth + "\n"
    assert "x" in read_yaml(_write(tmp_path, "ok.yaml", text))


# --- values in messages are bounded ------------------------------------------------------------


@pytest.mark.parametrize(
    "text",
    [
        "kind: rig\ncrane: {boom_length_m: '" + "9" * 200_000 + "'}\n",
        "kind: rig\ncrane: {boom_length_m: [" + ", ".join(["1"] * 5000) + "]}\n",
        "kind: rig\ncrane:\n  ? " + "k" * 100_000 + "\n  : 1\n",
        "kind: " + "x" * 100_000 + "\n",
    ],
    ids=["long-string", "long-list", "long-key", "long-kind"],
)
def test_no_message_line_holds_an_unbounded_value(tmp_path: Path, text: str) -> None:
    exc = _refused(lambda: load_rig(_write(tmp_path, "r.yaml", text)))
    for line in exc.problems:
        assert len(line) < 3 * MAX_VALUE_CHARS + 200, line
    assert "..." in str(exc)


# --- finite numbers and sane sensor figures ----------------------------------------------------


@pytest.mark.parametrize(
    ("key_path", "value"),
    [
        ("sensors.load_cell.noise_std", ".inf"),
        ("sensors.swing_angle.resolution", ".nan"),
        ("controller.limits.t_max_n", ".nan"),
        ("daemon.duration_s", ".inf"),
        ("crane.slew_deg", "-.inf"),
    ],
)
def test_non_finite_floats_are_refused(tmp_path: Path, key_path: str, value: str) -> None:
    *sections, leaf = key_path.split(".")
    text = "kind: rig\n" + "".join(f"{'  ' * i}{s}:\n" for i, s in enumerate(sections))
    text += f"{'  ' * len(sections)}{leaf}: {value}\n"
    exc = _refused(lambda: load_rig(_write(tmp_path, "r.yaml", text)))
    number = float(value.replace(".", ""))
    assert exc.problems == [f"{key_path}: value {number!r} is not allowed: {FINITE}"]


def test_a_non_finite_scenario_value_is_refused(tmp_path: Path) -> None:
    path = _write(tmp_path, "s.yaml", "kind: scenario\nname: x\nduration_s: .inf\n")
    assert "duration_s: value inf is not allowed" in str(_refused(lambda: load_scenario(path)))


@pytest.mark.parametrize(
    ("channel", "key", "value", "bound"),
    [
        ("load_cell", "noise_std", "1.0e+308", "1000"),
        ("crane_encoder", "resolution", "1.0e+4", "1000"),
        ("swing_angle", "noise_std", "20.0", "10"),
        ("ship_motion", "resolution", "11.0", "10"),
        ("load_cell", "delay_s", "2.0", "1"),
    ],
)
def test_absurd_sensor_figures_are_refused(
    tmp_path: Path, channel: str, key: str, value: str, bound: str
) -> None:
    text = f"kind: rig\nsensors:\n  {channel}: {{{key}: {value}}}\n"
    exc = _refused(lambda: load_rig(_write(tmp_path, "r.yaml", text)))
    assert exc.problems == [
        f"sensors.{channel}.{key}: value {float(value)!r} is not allowed: "
        f"Input should be less than or equal to {bound}"
    ]


def test_sensor_figures_at_their_bounds_are_accepted() -> None:
    rig = Rig.model_validate(
        {
            "sensors": {
                "load_cell": {"noise_std": 1e3, "resolution": 1e3},
                "swing_angle": {"noise_std": 10.0, "resolution": 10.0},
            }
        }
    )
    assert rig.sensors.load_cell.noise_std == 1e3 and rig.sensors.swing_angle.noise_std == 10.0


# --- what `ppcdm run` needs --------------------------------------------------------------------


def _rig_with(tmp_path: Path, **sections: dict) -> Path:
    data = yaml.safe_load(RIG_FILE.read_text(encoding="utf-8"))
    for name, values in sections.items():
        data[name] = values if values is None else {**(data.get(name) or {}), **values}
    return _write(tmp_path, "rig.yaml", yaml.safe_dump(data, sort_keys=False))


def test_the_shipped_rig_files_can_run() -> None:
    assert run_problems(load_rig(RIG_FILE)) == []
    assert run_problems(load_rig(DEMO_FILE)) == []


def test_sim_direct_without_a_plant_is_refused(tmp_path: Path) -> None:
    path = _rig_with(tmp_path, hal={"backend": "sim-direct"})
    assert (
        _refused(lambda: load_rig(path))
        .problems[0]
        .startswith("hal.backend: value 'sim-direct' needs a plant section")
    )


def test_sim_direct_with_a_plant_can_run(tmp_path: Path) -> None:
    path = _rig_with(tmp_path, hal={"backend": "sim-direct"}, plant={"scenario": "push"})
    assert load_rig(path).plant is not None


def test_the_virtual_bus_without_a_plant_is_refused(tmp_path: Path) -> None:
    path = _rig_with(tmp_path, hal={"bus": {"interface": "virtual", "channel": "x"}})
    exc = _refused(lambda: load_rig(path))
    assert len(exc.problems) == 1
    assert exc.problems[0].startswith("hal.bus.interface: value 'virtual' reaches only")


def test_a_socketcan_name_longer_than_an_interface_name_is_refused(tmp_path: Path) -> None:
    path = _rig_with(tmp_path, hal={"bus": {"interface": "socketcan", "channel": "c" * 16}})
    assert "hal.bus.channel: value 'cccccccccccccccc'" in str(_refused(lambda: load_rig(path)))
    ok = _rig_with(tmp_path, hal={"bus": {"interface": "socketcan", "channel": "c" * 15}})
    assert load_rig(ok).hal.bus.channel == "c" * 15


def test_a_status_socket_path_too_long_for_a_unix_socket_is_refused(tmp_path: Path) -> None:
    path = _rig_with(tmp_path, daemon={"status_socket": "/run/" + "s" * 103})
    assert "daemon.status_socket" in str(_refused(lambda: load_rig(path)))
    assert "108 bytes, a unix socket path has at most 107" in str(_refused(lambda: load_rig(path)))
    ok = _rig_with(tmp_path, daemon={"status_socket": "/run/" + "s" * 102})
    assert len(load_rig(ok).daemon.status_socket) == 107


def test_a_sensor_slower_than_the_staleness_limit_is_refused(tmp_path: Path) -> None:
    data = yaml.safe_load(RIG_FILE.read_text(encoding="utf-8"))
    data["sensors"]["ship_motion"].update(rate_hz=25.0, delay_s=0.01)  # 0.05 s between samples
    path = _write(tmp_path, "rig.yaml", yaml.safe_dump(data))
    exc = _refused(lambda: load_rig(path))
    assert exc.problems == [
        "sensors.ship_motion: a sample every 0.04 s (rate_hz) arriving 0.01 s late (delay_s) "
        "is older than controller.limits.stale_after_s (0.05 s) before the next: the "
        "supervisor would stop at once"
    ]


def test_a_nul_in_a_path_is_refused(tmp_path: Path) -> None:
    path = _rig_with(tmp_path, daemon={"record_dir": "rec\0ordings"})
    assert "daemon.record_dir" in str(_refused(lambda: load_rig(path)))
    over = _write(tmp_path, "o.yaml", 'kind: overlay\nbase: "a\\0b"\nset: {}\n')
    assert "base: required" in str(_refused(lambda: load_rig(over)))


def test_the_report_of_many_bad_values_is_bounded(tmp_path: Path) -> None:
    from ppcdm_ctrl.model.config_loader import MAX_PROBLEMS

    faults = "".join(f"  - {{sensor: sonar, kind: spike, start_s: {i}}}\n" for i in range(500))
    path = _write(tmp_path, "s.yaml", f"kind: scenario\nname: x\nfaults:\n{faults}")
    exc = _refused(lambda: load_scenario(path))
    assert len(exc.problems) == MAX_PROBLEMS + 1
    assert exc.problems[0].startswith("faults[0].sensor: value 'sonar'")
    assert exc.problems[-1] == f"... and {500 - MAX_PROBLEMS} more problems"
