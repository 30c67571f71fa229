"""tillsim.sweep: one input per combination, local runs, SLURM job-array scripts."""
import json
import os
import subprocess

import pytest

import tillsim.format as tf
from tillsim.builder import Simulation
from tillsim.sweep import Sweep, combinations


def make(name, mu, N):
    sim = Simulation(name)
    sim.set_domain(length=(0.1, 0.1, 0.1))
    sim.add_random_grains(4, radius_mean=0.01, seed=3)
    sim.set_material(mu=mu)
    sim.set_top_wall("stress", sigma0=N, mass=1.0)
    sim.set_time(t_end=0.002, file_dt=0.001)
    return sim


def test_combinations():
    c = combinations({"a": [1, 2], "b": ["x", "y", "z"]})
    assert len(c) == 6 and c[0] == {"a": 1, "b": "x"} and c[1] == {"a": 1, "b": "y"} and c[-1] == {"a": 2, "b": "z"}
    for bad in ({}, {"a": []}, {"a": 3}, {"a": "abc"}):
        with pytest.raises(ValueError, match="^grid"):
            combinations(bad)


def test_inputs_manifest_and_slurm_script(tmp_path):
    os.chdir(tmp_path)
    sw = Sweep("sw", make, {"mu": [0.3, 0.5, 0.7], "N": [1e4, 2e4]})
    paths = sw.write_inputs("input")
    assert len(sw) == 6 and paths == [os.path.join("input", f"sw-{i:03d}.bin") for i in range(6)]
    s = tf.read(paths[4])  # mu = 0.7, N = 1e4
    assert tf.get_name(s) == "sw-004" and float(s["material/mu"]) == 0.7 and float(s["walls/top/sigma0"]) == 1e4
    man = json.load(open("input/sw.sweep.json"))
    assert man["tasks"][4] == {"index": 4, "name": "sw-004", "input": paths[4], "params": {"mu": 0.7, "N": 1e4}}
    script = sw.write_slurm("sw.sbatch", max_parallel=2, tillsim="/opt/tillsim/bin/tillsim", backend="cuda",
                            time="02:00:00", partition="gpu", gres="gpu:1", cpus_per_task=4,
                            setup=["echo setting up"])
    text = open(script).read()
    assert text.startswith("#!/bin/bash\n")
    for line in ["#SBATCH --array=0-5%2", "#SBATCH --job-name=sw", "#SBATCH --output=slurm/sw-%A_%a.out",
                 "#SBATCH --error=slurm/sw-%A_%a.err", "#SBATCH --time=02:00:00", "#SBATCH --partition=gpu",
                 "#SBATCH --gres=gpu:1", "#SBATCH --cpus-per-task=4", "echo setting up",
                 'input="${inputs[$SLURM_ARRAY_TASK_ID]}"',
                 'exec /opt/tillsim/bin/tillsim run "$input" --backend cuda --output-dir output --continue']:
        assert line in text.splitlines(), line
    for p in paths:
        assert f"  {p}" in text.splitlines()
    assert os.path.isdir("slurm") and os.access(script, os.X_OK)
    # the script is valid bash and picks the task's input
    body = text.replace("exec /opt/tillsim/bin/tillsim", "echo")
    r = subprocess.run(["bash", "-c", body], env=dict(os.environ, SLURM_ARRAY_TASK_ID="3"), capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr
    # resubmitted, a task carries its series on from the newest snapshot (the program's --continue)
    assert r.stdout.splitlines()[-1] == "run input/sw-003.bin --backend cuda --output-dir output --continue"
    text2 = open(sw.write_slurm("w.sbatch", max_wall=3300, resume=False)).read()
    assert text2.splitlines()[-1].endswith("--output-dir output --max-wall 3300.0") and "--continue" not in text2
    with pytest.raises(ValueError, match="^max_wall"):
        sw.write_slurm("d.sbatch", max_wall=0)
    assert "--array=0-5\n" in open(sw.write_slurm("b.sbatch")).read()
    with pytest.raises(ValueError, match="^max_parallel"):
        sw.write_slurm("c.sbatch", max_parallel=0)


def test_sweep_checks(tmp_path):
    with pytest.raises(ValueError, match="^name"):
        Sweep("bad name", make, {"mu": [0.1]})
    sw = Sweep("ok", make, {"mu": [0.1], "N": [1.0]})
    with pytest.raises(ValueError, match="write_inputs"):
        sw.write_slurm(str(tmp_path / "x.sbatch"))
    sw2 = Sweep("ok", lambda name, **kw: 3, {"a": [1]})
    with pytest.raises(ValueError, match="^make must return"):
        sw2.write_inputs(str(tmp_path / "in"))


def test_run_local(tmp_path):
    exe = os.environ.get("TILLSIM_BIN")
    if not exe or not os.path.exists(exe):
        pytest.skip("TILLSIM_BIN is not set (ctest sets it)")
    os.chdir(tmp_path)
    sw = Sweep("loc", make, {"mu": [0.3, 0.5], "N": [1e3]})
    sw.write_inputs("input")
    res = sw.run_local(backend="cpu", quiet=True, threads=1)
    assert sorted(res) == [0, 1]
    for i in (0, 1):
        assert res[i] and res[i][-1].endswith(f"loc-{i:03d}.output00002.bin")
    # run again into the same folder: refused unless told to carry on or to start again
    from tillsim.run import RunError, read_status
    with pytest.raises(RunError) as e:
        sw.run_local(backend="cpu", quiet=True, threads=1)
    assert e.value.returncode == 2 and "--continue" in str(e.value)
    again = sw.run_local(backend="cpu", quiet=True, threads=1, resume=True)
    assert again == res and read_status("loc-000")["last_file"] == res[0][-1]
    assert sw.run_local(backend="cpu", quiet=True, threads=1, overwrite=True) == res


def test_slurm_task_submitted_again_carries_on_and_a_finished_one_keeps_its_status(tmp_path):
    """The job-array script run as task 0 three times: the first runs to the end, the second
    and third find it finished (exit 0) and leave its snapshots and status file as they were."""
    exe = os.environ.get("TILLSIM_BIN")
    if not exe or not os.path.exists(exe):
        pytest.skip("TILLSIM_BIN is not set (ctest sets it)")
    os.chdir(tmp_path)
    sw = Sweep("sub", make, {"mu": [0.3], "N": [1e3]})
    sw.write_inputs("input")
    script = sw.write_slurm("sub.sbatch", tillsim=exe, backend="cpu")
    env = dict(os.environ, SLURM_ARRAY_TASK_ID="0", OMP_NUM_THREADS="1")
    first = subprocess.run(["bash", script], env=env, capture_output=True, text=True)
    assert first.returncode == 0, first.stderr
    snaps = sorted(os.listdir("output"))
    status = open("output/sub-000.status").read()
    assert "last_file output/sub-000.output00002.bin" in status and "state finished (t_end)" in status
    for _ in range(2):
        r = subprocess.run(["bash", script], env=env, capture_output=True, text=True)
        assert r.returncode == 0 and "already finished" in r.stderr, r.stderr
        assert sorted(os.listdir("output")) == snaps and open("output/sub-000.status").read() == status
