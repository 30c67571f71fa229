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
                 'exec /opt/tillsim/bin/tillsim run "$input" --backend cuda --output-dir output']:
        assert line in text.splitlines(), line
    for p in paths:
        assert f"  {p}" in text.splitlines()
    assert os.path.isdir("slurm") and os.access(script, os.X_OK)
    # the script is valid bash and picks the task's input
    body = text.replace("exec /opt/tillsim/bin/tillsim", "echo")
    r = subprocess.run(["bash", "-c", body], env=dict(os.environ, SLURM_ARRAY_TASK_ID="3"), capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[-1] == "run input/sw-003.bin --backend cuda --output-dir output"
    # resubmitted: a task with snapshots continues from its newest one (numeric order)
    os.makedirs("output", exist_ok=True)
    for k in (9, 10, 2):
        open(f"output/sw-003.output{k:05d}.bin", "w").close()
    r = subprocess.run(["bash", "-c", body], env=dict(os.environ, SLURM_ARRAY_TASK_ID="3"), capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[-1] == "run output/sw-003.output00010.bin --backend cuda --output-dir output"
    r = subprocess.run(["bash", "-c", body], env=dict(os.environ, SLURM_ARRAY_TASK_ID="2"), capture_output=True,
                       text=True)
    assert r.stdout.splitlines()[-1] == "run input/sw-002.bin --backend cuda --output-dir output"
    text2 = open(sw.write_slurm("w.sbatch", max_wall=3300, resume=False)).read()
    assert text2.splitlines()[-1].endswith("--output-dir output --max-wall 3300.0") and "names=(" not in text2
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
