"""`tillsim run a.bin b.bin ...` and `--inputs LIST`: several runs in one process. Each member's
lines name it; a bad member is refused by name (exit 2) before anything is written; a wall-limit
stop exits 75 and `--continue` carries on only the unfinished members; a failed member exits 3
while the others finish."""
import os
import subprocess

import pytest

from tillsim.builder import Simulation
from tillsim.run import read_status


def _exe():
    exe = os.environ.get("TILLSIM_BIN")
    if not exe or not os.path.exists(exe):
        pytest.skip("TILLSIM_BIN is not set (ctest sets it)")
    return exe


def _run(*args, cwd):
    env = dict(os.environ, OMP_NUM_THREADS="1")
    return subprocess.run([_exe(), "run", *args, "--backend", "cpu", "--log-every", "0"], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=120)


def _member(folder, name, n, t_end, dt=None):
    sim = Simulation(name)
    sim.set_domain(length=(0.1, 0.1, 0.1))
    sim.add_random_grains(n, radius_mean=0.01, seed=4)
    sim.set_time(t_end=t_end, file_dt=0.001, dt=dt)
    return sim.write(os.path.join(folder, name + ".bin"))


def _state(out, name):
    return read_status(name, out)["state"]


def test_an_input_list_runs_every_member_with_its_own_outputs(tmp_path):
    os.makedirs(tmp_path / "inputs")
    _member(tmp_path / "inputs", "a", 6, 0.002)
    _member(tmp_path / "inputs", "b", 9, 0.003)
    (tmp_path / "inputs" / "list.txt").write_text("# two members\na.bin\n\n  b.bin\n")
    r = _run("--inputs", "inputs/list.txt", "--output-dir", "out", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "tillsim: a: 6 grains" in r.stderr and "tillsim: b: 9 grains" in r.stderr, r.stderr
    assert "ensemble of 2 runs: 2 finished, 0 stopped, 0 failed; exit status 0" in r.stderr, r.stderr
    for name in ("a", "b"):
        assert _state(tmp_path / "out", name) == "finished (t_end)"
    assert sorted(os.listdir(tmp_path / "out"))[:2] == ["a.output00000.bin", "a.output00001.bin"]


def test_a_bad_member_or_a_name_given_twice_is_refused_before_anything_is_written(tmp_path):
    a = _member(tmp_path, "a", 6, 0.002)
    (tmp_path / "broken.bin").write_bytes(b"not a tillsim file")
    r = _run(a, "broken.bin", "--output-dir", "out", cwd=tmp_path)
    assert r.returncode == 2 and "broken.bin" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    r = _run(a, a, "--output-dir", "out", cwd=tmp_path)
    assert r.returncode == 2 and "meta/name is 'a'" in r.stderr, r.stderr
    assert not os.path.exists(tmp_path / "out") or not os.listdir(tmp_path / "out")


def test_a_wall_limit_exits_75_and_continue_carries_on_only_the_unfinished(tmp_path):
    quick = _member(tmp_path, "quick", 6, 1e-4)  # (fewer steps than a chunk: it ends before any check)
    slow = _member(tmp_path, "slow", 9, 0.05)
    r = _run(quick, slow, "--output-dir", "out", "--max-wall", "1e-6", cwd=tmp_path)
    assert r.returncode == 75, r.stderr
    assert "stopped at the wall-clock limit (--max-wall): slow;" in r.stderr, r.stderr
    assert _state(tmp_path / "out", "quick") == "finished (t_end)"
    assert _state(tmp_path / "out", "slow") == "stopped (wall limit)"
    r = _run(quick, slow, "--output-dir", "out", "--continue", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "quick is already finished" in r.stderr and "continuing slow from" in r.stderr, r.stderr
    assert _state(tmp_path / "out", "slow") == "finished (t_end)"


def test_a_member_that_fails_exits_3_and_the_others_finish(tmp_path):
    good = _member(tmp_path, "good", 6, 0.002)
    bad = _member(tmp_path, "bad", 6, 0.5, dt=1e-3)  # 1e-3 s is far above the bound: the watchdog stops it
    r = _run(good, bad, "--output-dir", "out", "--force", cwd=tmp_path)
    assert r.returncode == 3, r.stderr
    assert "tillsim: run failed: bad: watchdog" in r.stderr, r.stderr
    assert _state(tmp_path / "out", "good") == "finished (t_end)"
    assert _state(tmp_path / "out", "bad").startswith("failed: ")
