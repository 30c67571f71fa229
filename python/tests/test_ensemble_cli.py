"""`tillsim run a.bin b.bin ...` and `--inputs LIST`: several runs in one process. Each member's
lines name it; a bad member is refused by name (exit 2) before anything is written; a wall-limit
stop exits 75 and `--continue` carries on only the unfinished members; a failed member exits 3
while the others finish."""
import os
import re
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


def _wide(folder, name, lz):
    """Eight grains in a wide, flat box: the contact cell grid (cells 0.02 m wide, 1780 x 1780 in
    x and y) takes the memory, lz / 0.02 layers of it (~38 MB each); three steps."""
    sim = Simulation(name)
    sim.set_domain(length=(35.6, 35.6, lz))
    sim.add_random_grains(8, radius_mean=0.01, seed=4)
    sim.set_time(t_end=3e-6, file_dt=1.0, dt=1e-6)
    return sim.write(os.path.join(folder, name + ".bin"))


def _needs(path, cwd):
    """The bytes the CPU backend needs for the input `path` alone (from its refusal under a 1-byte limit)."""
    r = _run(path, "--output-dir", "probe", "--memory-limit", "1", cwd=cwd)
    m = re.search(r"needs [\d.e+-]+ GiB \((\d+) bytes\)", r.stderr)
    assert r.returncode == 3 and m, r.stderr
    return int(m.group(1))


def _refused_together(r, out, total, limit):
    """Exit 3 with one line naming the total, the limit and the fix, and nothing written."""
    assert r.returncode == 3, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    for piece in (f"({total} bytes) together", f"are available ({limit}", "run fewer members per process"):
        assert piece in r.stderr, (piece, r.stderr)
    assert not os.path.exists(out) or not [f for f in os.listdir(out) if not f.endswith(".lock")], os.listdir(out)


def test_members_that_fit_alone_but_not_together_are_refused_before_anything_runs(tmp_path):
    a, b = _member(tmp_path, "a", 6, 0.002), _member(tmp_path, "b", 9, 0.002)
    total = _needs(a, tmp_path) + _needs(b, tmp_path)
    r = _run(a, b, "--output-dir", "out", "--memory-limit", str(total - 1), cwd=tmp_path)
    _refused_together(r, tmp_path / "out", total, "--memory-limit")
    r = _run(a, b, "--output-dir", "out", "--memory-limit", str(total), cwd=tmp_path)  # exactly the total fits
    assert r.returncode == 0, r.stderr


def test_the_address_space_limit_binds_the_members_total(tmp_path):
    """Under RLIMIT_AS each of two members fits the room left, the two together do not."""
    resource = pytest.importorskip("resource")
    huge, member = _wide(tmp_path, "huge", 2.0), _wide(tmp_path, "m", 0.12)  # ~3.8 GB; ~230 MB
    need = _needs(member, tmp_path)
    limit = 2 << 30

    def run_under(*args):
        env = dict(os.environ, OMP_NUM_THREADS="1")
        return subprocess.run([_exe(), "run", *args, "--backend", "cpu", "--log-every", "0", "--output-dir", "out"],
                              capture_output=True, text=True, cwd=tmp_path, env=env, timeout=120,
                              preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_AS, (limit, limit)))
    probe = run_under(huge)  # the room under the limit, less what the program maps before it allocates
    m = re.search(r"only [\d.e+-]+ GiB \((\d+) bytes\) are available \(RLIMIT_AS", probe.stderr)
    if not m:
        pytest.skip(f"RLIMIT_AS does not bind here: {probe.stderr.strip()}")
    mapped = limit - int(m.group(1))
    limit = mapped + need * 3 // 2  # room for one member and a half
    other = _wide(tmp_path, "n", 0.12)
    _refused_together(run_under(member, other), tmp_path / "out", 2 * need, "RLIMIT_AS")
