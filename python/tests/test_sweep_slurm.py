"""A sweep on a real SLURM: a private slurmctld + slurmd + munged on localhost (tools/slurm-localhost).
Skipped, with the reason, where those daemons cannot be started (not installed, not root, ...)."""
import os
import pathlib
import shutil
import subprocess
import time

import numpy as np
import pytest

import tillsim.format as tf
from tillsim.sweep import Sweep

from test_sweep import make_long

HELPER = pathlib.Path(__file__).resolve().parents[2] / "tools" / "slurm-localhost"
NEEDED = ("munged", "mungekey", "slurmctld", "slurmd", "sbatch", "squeue", "sacct", "scontrol", "sinfo")


@pytest.fixture(scope="module")
def slurm(tmp_path_factory):
    """The environment for SLURM's commands (SLURM_CONF) of a single-node SLURM on localhost."""
    missing = [p for p in NEEDED if not shutil.which(p) and not os.path.exists(f"/usr/sbin/{p}")]
    if missing:
        pytest.skip(f"no SLURM on this machine ({', '.join(missing)} missing: apt-get install slurm-wlm munge)")
    if os.geteuid() != 0:
        pytest.skip("a localhost SLURM needs root (slurmd)")
    d = tmp_path_factory.mktemp("slurm")
    try:
        r = subprocess.run([str(HELPER), "start", str(d)], capture_output=True, text=True, timeout=90)
        why = r.stderr.strip() if r.returncode else ""
    except subprocess.TimeoutExpired:
        why = "tools/slurm-localhost start took over 90 s"
    if why:
        subprocess.run([str(HELPER), "stop", str(d)], capture_output=True, timeout=60)
        pytest.skip(f"the SLURM daemons could not be started on localhost: {why}")
    try:
        yield dict(os.environ, SLURM_CONF=str(d / "slurm.conf"))
    finally:
        subprocess.run([str(HELPER), "stop", str(d)], capture_output=True, timeout=60)


def _wait(job, env, timeout_s=180):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        q = subprocess.run(["squeue", "-h", "-j", job, "-o", "%i %T"], capture_output=True, text=True, env=env)
        if q.returncode == 0 and not q.stdout.strip():
            return
        time.sleep(1)
    subprocess.run(["scancel", job], env=env)
    pytest.fail(f"the array job {job} did not end within {timeout_s} s: {q.stdout.strip()}")


def test_sweep_finishes_itself_on_slurm(slurm, tmp_path, monkeypatch):
    """Every 200-step chunk stops on --max-wall, so each task needs two continuations: the array
    requeues its tasks until all are finished, with the state of an uninterrupted run, and SLURM
    records no failure."""
    exe = os.environ.get("TILLSIM_BIN")
    if not exe or not os.path.exists(exe):
        pytest.skip("TILLSIM_BIN is not set (ctest sets it)")
    monkeypatch.chdir(tmp_path)
    grid = {"mu": [0.3, 0.5], "N": [1e3]}
    sw = Sweep("sl", make_long, grid)
    sw.write_inputs("input")
    script = sw.write_slurm("sl.sbatch", backend="cpu", max_wall=1e-6, cpus_per_task=1)
    job = _submit(script, slurm)
    logs = "".join(p.read_text() for p in sorted(tmp_path.glob("slurm/*.out")))
    rows = sw.status()
    assert [r["state"] for r in rows] == ["finished", "finished"], logs
    assert all(r["attempts"] >= 3 for r in rows), [r["attempts"] for r in rows]  # >= 2 continuations each
    ref = Sweep("sl", make_long, grid)
    ref.write_inputs("input")
    want = ref.run_local(backend="cpu", quiet=True, threads=1, output_dir="ref")
    for row in rows:
        final, expect = tf.read(row["last_file"]), tf.read(want[row["index"]][-1])
        assert sorted(final) == sorted(expect)
        for key in expect:  # bit for bit (the snapshot numbers differ: each stop adds one)
            if key != "time/file_index":
                assert np.array_equal(final[key], expect[key]), key
    # SLURM: each task COMPLETED after its requeues; no record FAILED
    tasks = _tasks(job, slurm)
    assert [t["ArrayTaskId"] for t in tasks] == ["0", "1"], tasks
    for t in tasks:
        assert t["JobState"] == "COMPLETED" and t["ExitCode"] == "0:0" and int(t["Restarts"]) >= 2, t
    acct = subprocess.run(["sacct", "-c", "-n", "-P", "-o", "jobid,state,exitcode"], capture_output=True, text=True,
                          env=slurm).stdout.split()
    states = [a.split("|")[1] for a in acct]
    assert len(states) >= 6 and "FAILED" not in states and states.count("COMPLETED") == 2, acct  # 2 tasks
    assert subprocess.run(["squeue", "-h"], capture_output=True, text=True, env=slurm).stdout.strip() == ""
    print(f"\nslurm job {job}: attempts per task {[r['attempts'] for r in rows]}; sacct -c states {states}")
    # submitted again: the finished tasks return at once, their status files untouched
    before = {p: p.read_bytes() for p in sorted(tmp_path.glob("output/sl-*"))}
    again = _submit(script, slurm)
    assert [t["JobState"] for t in _tasks(again, slurm)] == ["COMPLETED", "COMPLETED"]
    assert {p: p.read_bytes() for p in sorted(tmp_path.glob("output/sl-*"))} == before
    # bad input (exit 2) ends FAILED at once, also with retries
    bad = Sweep("bd", make_long, {"mu": [0.3], "N": [1e3]})
    bad.write_inputs("input")
    open("input/bd-000.bin", "wb").write(b"not a tillsim file")
    failed = _submit(bad.write_slurm("bd.sbatch", backend="cpu", max_wall=1e-6, cpus_per_task=1, retries=2), slurm)
    t = _tasks(failed, slurm)[0]
    assert (t["JobState"], t["ExitCode"], t["Restarts"]) == ("FAILED", "2:0", "0"), t
    assert bad.status()[0]["state"] == "failed" and bad.status()[0]["detail"] == "exit 2"


def test_ensemble_sweep_continues_its_members_on_slurm(slurm, tmp_path, monkeypatch):
    """per_gpu=2: three tasks in two array tasks, each an ensemble whose every chunk stops on
    --max-wall; each array task requeues itself until its members are finished, each in the state
    of its run alone, and SLURM records no failure."""
    exe = os.environ.get("TILLSIM_BIN")
    if not exe or not os.path.exists(exe):
        pytest.skip("TILLSIM_BIN is not set (ctest sets it)")
    monkeypatch.chdir(tmp_path)
    grid = {"mu": [0.3, 0.4, 0.5], "N": [1e3]}
    sw = Sweep("en", make_long, grid)
    sw.write_inputs("input")
    job = _submit(sw.write_slurm("en.sbatch", backend="cpu", max_wall=1e-6, cpus_per_task=1, per_gpu=2), slurm)
    logs = "".join(p.read_text() for p in sorted(tmp_path.glob("slurm/*.out")))
    rows = sw.status()
    assert [r["state"] for r in rows] == ["finished"] * 3, logs
    assert all(r["attempts"] >= 3 for r in rows), [r["attempts"] for r in rows]
    assert "tillsim run input/en-000.bin input/en-001.bin --backend cpu" in logs, logs  # one program for two
    assert open("output/en-000.attempts").read().splitlines()[1].startswith("exit=75 ")  # its own end
    ref = Sweep("en", make_long, grid)
    ref.write_inputs("input")
    want = ref.run_local(backend="cpu", quiet=True, threads=1, output_dir="ref")
    for row in rows:
        final, expect = tf.read(row["last_file"]), tf.read(want[row["index"]][-1])
        assert sorted(final) == sorted(expect)
        for key in expect:  # bit for bit (the snapshot numbers differ: each stop adds one)
            if key != "time/file_index":
                assert np.array_equal(final[key], expect[key]), (row["name"], key)
    tasks = _tasks(job, slurm)
    assert [t["ArrayTaskId"] for t in tasks] == ["0", "1"], tasks
    for t in tasks:
        assert t["JobState"] == "COMPLETED" and t["ExitCode"] == "0:0" and int(t["Restarts"]) >= 2, t
    print(f"\nslurm job {job}: attempts per member {[r['attempts'] for r in rows]}")


def _submit(script, env):
    """sbatch the script and wait for its array to end; the array job's id."""
    r = subprocess.run(["sbatch", "--parsable", script], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    job = r.stdout.strip().split(";")[0]
    _wait(job, env)
    return job


def _tasks(job, env):
    """`scontrol show job` of each task of an array job as a dict, in task order."""
    show = subprocess.run(["scontrol", "-o", "show", "job", job], capture_output=True, text=True, env=env).stdout
    tasks = [dict(w.split("=", 1) for w in line.split() if "=" in w) for line in show.splitlines()]
    return sorted(tasks, key=lambda t: int(t["ArrayTaskId"]))
