"""load_rig_isolated: the reload's parse in a child process gives what load_rig gives, and turns
every failure of the child (its ConfigError, an exception, the memory or time limit) into a
ConfigError naming the file. Each case starts a Python process (~1 s on a busy machine)."""

from __future__ import annotations

import signal
from pathlib import Path

import pytest

from ppcdm_ctrl.model.config_loader import ConfigError
from ppcdm_ctrl.model.isolated_load import _failure, load_rig_isolated
from ppcdm_ctrl.model.params import load_rig

REPO = Path(__file__).resolve().parents[3]
DEMO = REPO / "config" / "demo.yaml"
BOMB = (
    "kind: rig\na: &a [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\n"
    + "".join(
        f"{c}: &{c} [{', '.join([f'*{p}'] * 10)}]\n"
        for p, c in zip("abcdefgh", "bcdefghi", strict=True)
    )
    + "name: *i\n"
)


def test_a_valid_file_gives_the_rig_load_rig_gives() -> None:
    assert load_rig_isolated(DEMO) == load_rig(DEMO)


def test_the_childs_config_error_is_raised_as_is(tmp_path: Path) -> None:
    path = tmp_path / "rig.yaml"
    path.write_text(DEMO.read_text(encoding="utf-8") + "controller: {}\n", encoding="utf-8")
    with pytest.raises(ConfigError) as isolated:
        load_rig_isolated(path)
    with pytest.raises(ConfigError) as direct:
        load_rig(path)
    assert isolated.value.path == direct.value.path == str(path)
    assert isolated.value.problems == direct.value.problems
    assert "key 'controller' given twice" in isolated.value.problems[0]


def test_an_alias_bomb_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "bomb.yaml"
    path.write_text(BOMB, encoding="utf-8")
    with pytest.raises(ConfigError, match="with the aliases expanded"):
        load_rig_isolated(path)


def test_a_child_that_dies_is_a_config_error(tmp_path: Path) -> None:
    """16 MiB of address space is too little to even import pydantic: the child fails."""
    with pytest.raises(ConfigError) as info:
        load_rig_isolated(DEMO, memory_mb=16)
    assert info.value.path == str(DEMO)
    (problem,) = info.value.problems
    assert problem.startswith("validating it in a child process failed (")


def test_a_child_killed_by_a_signal_names_the_signal() -> None:
    """A wait status of a signal's number alone: killed by it (SIGXCPU at the CPU limit, the
    kernel's SIGKILL); a real-time signal has no name and is given by number."""
    tail = b"Traceback (most recent call last):\n  ...\nMemoryError\n"
    killed = _failure(signal.SIGKILL, tail)
    assert killed == "validating it in a child process failed (killed by SIGKILL): MemoryError"
    rt = signal.SIGRTMIN + 3
    assert f"(signal {rt}): no message" in _failure(rt, b"")


def test_a_child_past_its_time_is_killed_and_a_config_error() -> None:
    """No Python starts in a millisecond: the timeout path, without a file that hangs."""
    with pytest.raises(ConfigError) as info:
        load_rig_isolated(DEMO, timeout_s=0.001)
    assert info.value.problems == ["validation did not finish within 0.001 s: child process killed"]
