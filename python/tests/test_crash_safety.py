"""Crash safety: a run killed with SIGKILL at random moments always leaves its newest
snapshot intact, and a restart from it reproduces the uninterrupted run's next snapshot bit for
bit (CPU backend); SIGTERM ends a run cleanly with a final snapshot."""
import glob
import os
import random
import signal
import subprocess
import time

import numpy as np
import pytest

import tillsim.format as tf
from tillsim.builder import Simulation

BIN = os.environ.get("TILLSIM_BIN")
pytestmark = pytest.mark.skipif(not BIN or not os.path.exists(BIN), reason="TILLSIM_BIN (the tillsim program) not set")

ENV = dict(os.environ, OMP_NUM_THREADS="1")
KILL_ITERATIONS = 24
KILL_BUDGET_S = 30.0


def make_input(tmp_path, name="ks", t_end_snapshots=40):
    sim = Simulation(name)
    sim.set_domain(length=(0.12, 0.12, 0.3), periodic=(True, True))
    sim.add_random_grains(200, radius_mean=0.01, radius_rel_std=0.05, seed=3)
    sim.set_material(E=7e8, mu=0.5, rho_s=2600.0)
    sim.set_bottom_wall(True)
    dt = 0.07 * sim.critical_dt()
    sim.set_time(t_end=t_end_snapshots * 300 * dt, file_dt=300 * dt, dt=dt)
    path = str(tmp_path / f"{name}.bin")
    sim.write(path)
    return path


def snapshots(out):
    return sorted(glob.glob(os.path.join(out, "*.output?????.bin")))


def run(args, **kw):
    return subprocess.run([BIN, "run", *args, "--backend", "cpu", "--quiet"], env=ENV, capture_output=True, text=True,
                          **kw)


def same_state(a, b, ignore=("time/t_end",)):
    """Every section equal bit for bit (except `ignore`)."""
    sa, sb = tf.read(a, mmap=False), tf.read(b, mmap=False)
    assert sorted(sa) == sorted(sb)
    for k in sa:
        if k in ignore:
            continue
        x, y = np.asarray(sa[k]), np.asarray(sb[k])
        assert x.dtype == y.dtype and x.shape == y.shape, k
        assert x.tobytes() == y.tobytes(), f"section {k} differs"


def read_status(path):
    """tillsim.run.read_status of output/NAME.status, with every line present (never half-written)."""
    from tillsim.run import read_status as read
    lines = read(os.path.basename(path)[:-len(".status")], os.path.dirname(path))
    assert lines is not None, path
    assert {"time", "t_end", "percent", "step", "last_file", "state", "backend"} <= set(lines), lines
    return lines


def test_sigkill_at_random_moments_leaves_a_restartable_snapshot(tmp_path):
    inp = make_input(tmp_path)
    ref = str(tmp_path / "ref")
    t0 = time.monotonic()
    r = run([inp, "--output-dir", ref])
    ref_wall = time.monotonic() - t0
    assert r.returncode == 0, r.stderr
    ref_snaps = snapshots(ref)
    assert len(ref_snaps) >= 30
    by_name = {os.path.basename(p): p for p in ref_snaps}

    rng = random.Random(7)
    killed = checked = restarted = corrupted = 0
    start = time.monotonic()
    for it in range(KILL_ITERATIONS):
        if it >= 20 and time.monotonic() - start > KILL_BUDGET_S:
            break
        out = str(tmp_path / f"kill{it}")
        p = subprocess.Popen([BIN, "run", inp, "--backend", "cpu", "--quiet", "--output-dir", out], env=ENV,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        if it % 4 == 3:
            time.sleep(rng.uniform(0.0, 0.3))  # during startup or the first snapshot
        else:  # at a random moment of the run proper (often mid-write of a snapshot)
            deadline = time.monotonic() + 10
            while not snapshots(out) and p.poll() is None and time.monotonic() < deadline:
                time.sleep(0.005)
            time.sleep(rng.uniform(0.0, min(0.8 * ref_wall, 0.7)))
        p.send_signal(signal.SIGKILL)
        p.wait()
        killed += p.returncode == -signal.SIGKILL
        snaps = snapshots(out)
        if os.path.exists(os.path.join(out, "ks.status")):
            read_status(os.path.join(out, "ks.status"))  # never a half-written status file
        if not snaps:
            continue
        # Every complete name reads back intact (a partial write only ever lives under *.tmp).
        for s in snaps:
            try:
                tf.read(s, mmap=False)
            except ValueError:
                corrupted += 1
                raise
        newest = snaps[-1]
        checked += 1
        # The C++ reader (structure + values) accepts it too.
        info = subprocess.run([BIN, "info", newest], env=ENV, capture_output=True, text=True)
        assert info.returncode == 0, info.stderr
        name = os.path.basename(newest)
        idx = int(name[-9:-4])
        nxt = name[:-9] + f"{idx + 1:05d}.bin"
        if nxt not in by_name:
            continue
        t_next = float(tf.read(by_name[nxt], mmap=False)["time/t"])
        rs = str(tmp_path / f"restart{it}")
        r = run([newest, "--output-dir", rs, "--t-end", repr(t_next)])
        assert r.returncode == 0, r.stderr
        same_state(os.path.join(rs, nxt), by_name[nxt])
        restarted += 1
    print(f"kill test: {killed} SIGKILLs, {checked} newest snapshots checked, {restarted} restarts compared "
          f"bit for bit, {corrupted} corrupted, {time.monotonic() - start:.1f} s (uninterrupted run {ref_wall:.1f} s)")
    assert corrupted == 0
    assert killed >= 20
    assert checked >= 15 and restarted >= 10


def test_sigterm_ends_the_run_with_a_final_snapshot(tmp_path):
    inp = make_input(tmp_path, name="term", t_end_snapshots=100000)
    out = str(tmp_path / "out")
    p = subprocess.Popen([BIN, "run", inp, "--backend", "cpu", "--quiet", "--output-dir", out], env=ENV,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 20
    while len(snapshots(out)) < 2 and time.monotonic() < deadline:
        time.sleep(0.02)
    assert len(snapshots(out)) >= 2
    time.sleep(0.05)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=20)
    assert p.returncode == 128 + signal.SIGTERM, err  # clean stop, but not a finished run
    st = read_status(os.path.join(out, "term.status"))
    assert st["state"] == "finished (signal)"
    final = snapshots(out)[-1]
    assert st["last_file"] == final
    s = tf.read(final, mmap=False)
    assert int(s["time/step"]) == int(st["step"]) > 0
    assert float(s["time/t"]) < float(s["time/t_end"])
    # The final snapshot is a restart file.
    info = subprocess.run([BIN, "info", final], env=ENV, capture_output=True, text=True)
    assert info.returncode == 0, info.stderr
    assert not glob.glob(os.path.join(out, "*.tmp"))


def test_max_wall_stops_with_a_snapshot_that_continues(tmp_path):
    """--max-wall (a batch job's time limit): exit 75, a final snapshot before t_end, status
    'finished (wall limit)', and the run continues from that snapshot."""
    from tillsim.run import EXIT_WALL_LIMIT, run
    inp = make_input(tmp_path, name="wall", t_end_snapshots=100000)
    out = str(tmp_path / "out")
    t0 = time.monotonic()
    p = subprocess.run([BIN, "run", inp, "--backend", "cpu", "--quiet", "--output-dir", out, "--max-wall", "1.0"],
                       env=ENV, capture_output=True, text=True, timeout=60)
    wall = time.monotonic() - t0
    assert p.returncode == EXIT_WALL_LIMIT == 75, p.stderr
    assert "--max-wall" in p.stderr and "continue with" in p.stderr
    assert 1.0 <= wall < 20.0
    st = read_status(os.path.join(out, "wall.status"))
    assert st["state"] == "finished (wall limit)" and st["backend"] == "cpu"
    final = snapshots(out)[-1]
    assert st["last_file"] == final
    s = tf.read(final, mmap=False)
    step = int(s["time/step"])
    assert step == int(st["step"]) > 0 and float(s["time/t"]) < float(s["time/t_end"])
    # The Python wrapper returns normally when it asked for the limit, and the run goes on.
    paths = run(final, backend="cpu", tillsim=BIN, output_dir=out, quiet=True, threads=1, max_wall=0.5)
    assert int(tf.read(paths[-1], mmap=False)["time/step"]) > step
    with pytest.raises(ValueError, match="max_wall"):
        run(final, backend="cpu", tillsim=BIN, output_dir=out, max_wall=0)
