"""The shipped 200-run sweep on a local Dask cluster of two workers, reached by its address
(the ``--scheduler`` path a real cluster takes). Slow tier: a few minutes on 2 cores."""

from __future__ import annotations

import pyarrow.parquet as pq
import pytest
from shipped_config import SWEEPS

from ppcdm_ctrl.cli.main import EXIT_OK, main
from ppcdm_ctrl.model.params import load_rig
from ppcdm_ctrl.tools.sweep_executor import local_cluster

SWEEP = SWEEPS / "hold-gains.yaml"


@pytest.mark.slow
def test_the_200_run_sweep_on_a_two_worker_cluster(tmp_path, capsys):
    with local_cluster(2) as cluster:
        rc = main(
            ["tune", str(SWEEP), "--out", str(tmp_path), "--scheduler", cluster.scheduler_address]
        )
    out = capsys.readouterr().out
    assert rc == EXIT_OK
    assert "throughput: 200 runs" in out and "on 2 workers" in out
    rows = pq.read_table(tmp_path / "results.parquet").to_pylist()
    assert len(rows) == 200 and len({r["run_id"] for r in rows}) == 200
    assert all(r["error"] == "" for r in rows)
    assert {r["scenario"] for r in rows} == {
        "table4-5deg",
        "table4-10deg",
        "sea-state-1",
        "sea-state-2",
    }
    # the overlay is the setting with the least mean swing space among those within limits
    best = load_rig(tmp_path / "best.yaml").controller.hold
    means: dict[tuple, list[float]] = {}
    for r in rows:
        key = (r["param:controller.hold.stiffness_n_m"], r["param:controller.hold.damping_n_s_m"])
        means.setdefault(key, []).append(r["swing_space_cm2"])
    ok = {
        k
        for k in means
        if all(
            r["safe_end"] and r["slack_events"] == 0 and r["cable_tension_max_n"] <= 300
            for r in rows
            if (r["param:controller.hold.stiffness_n_m"], r["param:controller.hold.damping_n_s_m"])
            == k
        )
    }
    want = min(ok, key=lambda k: sum(means[k]) / len(means[k]))
    assert (best.stiffness_n_m, best.damping_n_s_m) == want


@pytest.mark.slow
def test_ctrl_c_keeps_finished_runs_and_the_next_start_resumes(tmp_path, rig_file):
    import signal
    import subprocess
    import sys
    import time

    sweep = tmp_path / "sweep.yaml"
    text = SWEEP.read_text().replace("rig: ../rig.yaml", f"rig: {rig_file}")
    sweep.write_text(text.replace("duration_s: 20.0", "duration_s: 4.0"))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "ppcdm_ctrl.cli", "tune", str(sweep), "--out", str(out)]
    # SIGINT at its default in the child: a runner started in the background by a shell
    # without job control ignores SIGINT, the child inherits that and the sweep runs to its
    # end (seen when .ci/run was started with '&')
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    journal = out / "runs.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and (
        not journal.exists() or journal.read_text().count("\n") < 4
    ):
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    done = journal.read_text().count("\n")
    assert 4 <= done < 200
    assert f"interrupted: {done} of 200 runs are in" in stderr
    assert "no best.yaml until the sweep is complete" in stdout
    assert not (out / "best.yaml").exists()
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert again.returncode == 0, again.stderr
    assert f"throughput: {200 - done} runs" in again.stdout
    assert f"{done} runs resumed from the journal" in again.stdout
    assert (out / "best.yaml").exists()
