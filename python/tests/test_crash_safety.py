"""Crash safety of `tillsim run`'s outputs (CPU backend): a run killed with SIGKILL leaves its
newest snapshot intact and `--continue` carries it on to the uninterrupted run's bits; SIGTERM and
SIGINT end a run with a final snapshot and the status "stopped (signal)"; a full disk ends it with
exit 3, the status "failed: ..." and no partial snapshot; two runs of one name in one folder are
never both let in, and a run never overwrites or mixes with an earlier run's series unless told to
(--continue, --overwrite).  The randomised kill test is a soak test (pytest --soak)."""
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


def make_input(tmp_path, name="ks", t_end_snapshots=40, file_steps=300):
    sim = Simulation(name)
    sim.set_domain(length=(0.12, 0.12, 0.3), periodic=(True, True))
    sim.add_random_grains(200, radius_mean=0.01, radius_rel_std=0.05, seed=3)
    sim.set_material(E=7e8, mu=0.5, rho_s=2600.0)
    sim.set_bottom_wall(True)
    dt = 0.07 * sim.critical_dt()
    sim.set_time(t_end=t_end_snapshots * file_steps * dt, file_dt=file_steps * dt, dt=dt)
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


@pytest.mark.soak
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
    assert st["state"] == "stopped (signal)"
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
    'stopped (wall limit)', and the run continues from that snapshot."""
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
    assert st["state"] == "stopped (wall limit)" and st["backend"] == "cpu"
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


# --- deterministic kills, signals, a full disk, two runs of one name -----------------------------

def popen(args, **kw):
    return subprocess.Popen([BIN, "run", *args, "--backend", "cpu", "--quiet"], env=ENV, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, **kw)


def wait_for(cond, p, timeout=20.0, poll=0.001):
    """Polls cond() until true; False when the process p ended first or the time ran out."""
    deadline = time.monotonic() + timeout
    while not cond():
        if p.poll() is not None or time.monotonic() > deadline:
            return cond()
        time.sleep(poll)
    return True


def tmp_files(out):
    return sorted(glob.glob(os.path.join(out, "*.tmp")))


def status_of(out, name):
    return read_status(os.path.join(out, name + ".status"))


def test_sigkill_at_fixed_moments_then_continue_gives_the_uninterrupted_bits(tmp_path):
    """SIGKILL as soon as snapshot k is on disk (k = 1, 4, 8) and as soon as the temporary file
    of a later snapshot appears (mid-write, when the poll catches it): the newest snapshot reads
    back; the next run of the name names the dead run's lock it takes over and the partial files
    it removes, and `--continue` into the same folder ends with the uninterrupted run's final
    state bit for bit, its series and a 'finished' status."""
    inp = make_input(tmp_path, t_end_snapshots=10, file_steps=200)
    ref = str(tmp_path / "ref")
    r = run([inp, "--output-dir", ref])
    assert r.returncode == 0, r.stderr
    ref_names = [os.path.basename(p) for p in snapshots(ref)]
    assert len(ref_names) == 11
    moments = [("snapshot", 1), ("snapshot", 4), ("snapshot", 8), ("tmp", None)]
    for i, (what, k) in enumerate(moments):
        out = str(tmp_path / f"kill{i}")
        p = popen([inp, "--output-dir", out])
        if what == "snapshot":
            cond = lambda: os.path.exists(os.path.join(out, f"ks.output{k:05d}.bin"))  # noqa: E731
        else:
            def cond():  # a snapshot after the first one is being written
                return os.path.isdir(out) and any(f.endswith(".bin.tmp") and "output00000" not in f
                                                  for f in os.listdir(out))
        caught = wait_for(cond, p)
        p.send_signal(signal.SIGKILL)
        p.communicate()
        if what == "snapshot":
            assert caught and p.returncode == -signal.SIGKILL
        snaps = snapshots(out)
        for s in snaps:
            tf.read(s, mmap=False)  # every complete name reads back
        if os.path.exists(os.path.join(out, "ks.status")):
            assert status_of(out, "ks")["state"] == "running"  # SIGKILL leaves no time to say more
        partial = tmp_files(out)
        r = run([inp, "--output-dir", out])  # not without --continue: the earlier series is there
        assert r.returncode == 2 and "--continue" in r.stderr and "--overwrite" in r.stderr, r.stderr
        assert f"pid {p.pid}" in r.stderr, r.stderr  # the dead run's lock, taken over (and named)
        if partial:  # the next run of the name removes the partial files, and says so
            assert "partial files" in r.stderr and os.path.basename(partial[0]) in r.stderr, r.stderr
        assert not tmp_files(out)
        r = run([inp, "--output-dir", out, "--continue"])
        assert r.returncode == 0, r.stderr
        assert [os.path.basename(q) for q in snapshots(out)] == ref_names
        same_state(os.path.join(out, ref_names[-1]), os.path.join(ref, ref_names[-1]))
        st = status_of(out, "ks")
        assert st["state"] == "finished (t_end)" and st["last_file"] == os.path.join(out, ref_names[-1])
        assert not tmp_files(out) and not os.path.exists(os.path.join(out, "ks.lock"))


def test_partial_files_of_a_killed_run_are_removed_and_named(tmp_path):
    inp = make_input(tmp_path, t_end_snapshots=2, file_steps=200)
    out = tmp_path / "out"
    out.mkdir()
    planted = ["ks.output00003.bin.tmp", "ks.status.tmp", "ks.grains.00003.vtu.tmp"]
    for f in planted + ["other.output00001.bin.tmp", "ks2.status.tmp"]:
        (out / f).write_bytes(b"partial")
    r = subprocess.run([BIN, "run", inp, "--backend", "cpu", "--output-dir", str(out)], env=ENV, capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if "partial files" in ln]
    assert len(lines) == 1 and all(f in lines[0] for f in planted), r.stderr
    assert sorted(os.listdir(out)) == sorted(["ks.log.tsv", "ks.output00000.bin", "ks.output00001.bin", "ks.output00002.bin",
                                              "ks.status", "other.output00001.bin.tmp", "ks2.status.tmp"])


def test_a_signal_before_the_run_starts_still_stops_it_with_a_final_snapshot(tmp_path):
    """SIGTERM sent at once, held pending until the program installs its handlers (it arrives
    before any of the program's own code runs): the run stops after its first chunk with a final
    snapshot, exit 143 and the status 'stopped (signal)'."""
    inp = make_input(tmp_path, name="early", t_end_snapshots=100000)
    out = str(tmp_path / "out")
    p = popen([inp, "--output-dir", out], preexec_fn=lambda: signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM}))
    p.send_signal(signal.SIGTERM)
    try:
        _, err = p.communicate(timeout=20)
    finally:
        p.kill()
    assert p.returncode == 128 + signal.SIGTERM, err
    st = status_of(out, "early")
    final = snapshots(out)[-1]
    assert st["state"] == "stopped (signal)" and st["last_file"] == final
    assert int(tf.read(final, mmap=False)["time/step"]) == int(st["step"]) > 0
    assert not tmp_files(out) and not os.path.exists(os.path.join(out, "early.lock"))


def test_sigint_late_stops_with_a_final_snapshot_and_says_stopped(tmp_path):
    inp = make_input(tmp_path, name="late", t_end_snapshots=100000, file_steps=200)
    out = str(tmp_path / "out")
    p = subprocess.Popen([BIN, "run", inp, "--backend", "cpu", "--output-dir", out, "--quiet"], env=ENV,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    assert wait_for(lambda: len(snapshots(out)) >= 4, p)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=20)
    assert p.returncode == 128 + signal.SIGINT, err
    st = status_of(out, "late")
    final = snapshots(out)[-1]
    assert st["state"] == "stopped (signal)" and st["last_file"] == final and len(snapshots(out)) >= 5
    assert not tmp_files(out)
    # the end line of a stopped run does not call it finished
    p = subprocess.run([BIN, "run", final, "--backend", "cpu", "--output-dir", out, "--max-wall", "0.001"], env=ENV,
                       capture_output=True, text=True)
    assert p.returncode == 75, p.stderr
    assert "stopped (wall limit)" in p.stderr and "finished" not in p.stderr, p.stderr


def check_failed_on_full_disk(out, name, expect_snapshots):
    st = status_of(out, name)
    assert st["state"].startswith("failed: "), st
    snaps = snapshots(out)
    assert len(snaps) == expect_snapshots
    for s in snaps:
        tf.read(s, mmap=False)
    assert st["last_file"] == (snaps[-1] if snaps else "")
    assert not tmp_files(out), tmp_files(out)


def test_a_file_size_limit_fails_the_run_with_exit_3_and_says_so(tmp_path):
    """RLIMIT_FSIZE below a snapshot's size (a cluster's `ulimit -f`): exit 3, the status
    'failed: ...', no snapshot and no partial file, instead of a death by SIGXFSZ."""
    import resource
    inp = make_input(tmp_path, name="fs", t_end_snapshots=3, file_steps=200)
    out = str(tmp_path / "out")
    limit = 20000  # bytes: above the status file, below one snapshot (~38 kB)
    r = subprocess.run([BIN, "run", inp, "--backend", "cpu", "--quiet", "--output-dir", out], env=ENV,
                       capture_output=True, text=True,
                       preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit)))
    assert r.returncode == 3, (r.returncode, r.stderr)
    assert "fs.output00000.bin" in r.stderr
    check_failed_on_full_disk(out, "fs", 0)


def test_a_full_disk_fails_the_run_with_exit_3_and_keeps_the_complete_snapshots(tmp_path):
    """A tmpfs with room for three snapshots: the fourth cannot be written; exit 3, the status
    'failed: ...' naming the last complete snapshot, and no partial file."""
    inp = make_input(tmp_path, name="df", t_end_snapshots=10, file_steps=200)
    out = tmp_path / "small"
    out.mkdir()
    size = os.path.getsize(inp)
    pages = -(-size // 4096)
    m = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={(3 * pages + 3) * 4096}", "tmpfs", str(out)],
                       capture_output=True, text=True)
    if m.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs ({m.stderr.strip()}); "
                    "the file-size-limit test covers the disk-full path")
    try:
        r = subprocess.run([BIN, "run", inp, "--backend", "cpu", "--quiet", "--output-dir", str(out)], env=ENV,
                           capture_output=True, text=True)
        assert r.returncode == 3, (r.returncode, r.stderr)
        assert "No space left" in r.stderr
        check_failed_on_full_disk(str(out), "df", 3)
        assert "No space left" in status_of(str(out), "df")["state"]
    finally:
        subprocess.run(["umount", "-l", str(out)], capture_output=True)


def test_a_second_run_of_a_name_in_one_folder_is_refused_naming_the_first(tmp_path):
    inp = make_input(tmp_path, name="two", t_end_snapshots=100000)
    out = str(tmp_path / "out")
    first = popen([inp, "--output-dir", out])
    try:
        assert wait_for(lambda: len(snapshots(out)) >= 1, first)
        second = run([inp, "--output-dir", out])
        assert second.returncode == 2, second.stderr
        assert f"pid {first.pid}" in second.stderr and "two.lock" in second.stderr, second.stderr
        assert len(second.stderr.strip().splitlines()) == 1
        # a continuation of the same series is refused as well
        cont = run([snapshots(out)[0], "--output-dir", out, "--continue"])
        assert cont.returncode == 2 and f"pid {first.pid}" in cont.stderr, cont.stderr
        assert first.poll() is None
    finally:
        first.send_signal(signal.SIGTERM)
        first.communicate(timeout=20)
    assert first.returncode == 128 + signal.SIGTERM
    assert status_of(out, "two")["state"] == "stopped (signal)"


def test_two_runs_started_together_one_runs_and_the_other_is_refused(tmp_path):
    inp = make_input(tmp_path, name="tog", t_end_snapshots=6, file_steps=200)
    ref = str(tmp_path / "ref")
    assert run([inp, "--output-dir", ref]).returncode == 0
    out = str(tmp_path / "out")
    ps = [popen([inp, "--output-dir", out]) for _ in range(2)]
    errs = [p.communicate(timeout=30)[1] for p in ps]
    rcs = sorted(p.returncode for p in ps)
    assert rcs == [0, 2], (rcs, errs)
    assert [os.path.basename(q) for q in snapshots(out)] == [os.path.basename(q) for q in snapshots(ref)]
    for q in snapshots(ref):
        same_state(os.path.join(out, os.path.basename(q)), q)


def test_existing_outputs_are_refused_unless_continue_or_overwrite(tmp_path):
    inp = make_input(tmp_path, name="ex", t_end_snapshots=6, file_steps=200)
    out = str(tmp_path / "out")
    assert run([inp, "--output-dir", out]).returncode == 0
    before = {q: open(q, "rb").read() for q in snapshots(out)}
    status_before = open(os.path.join(out, "ex.status")).read()
    # a second run of the input: refused in one line naming the files and the fix; nothing touched
    r = run([inp, "--output-dir", out])
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert "ex.output00000.bin" in r.stderr and "--continue" in r.stderr and "--overwrite" in r.stderr
    assert {q: open(q, "rb").read() for q in snapshots(out)} == before
    assert open(os.path.join(out, "ex.status")).read() == status_before
    # the finished run resubmitted (its newest snapshot, or --continue): says so, exit 0, touches nothing
    for args in ([snapshots(out)[-1]], [inp, "--continue"]):
        r = run([*args, "--output-dir", out])
        assert r.returncode == 0 and "already finished" in r.stderr, r.stderr
        assert {q: open(q, "rb").read() for q in snapshots(out)} == before
        assert open(os.path.join(out, "ex.status")).read() == status_before
    # a continuation from an older snapshot would overwrite the newer ones: refused
    r = run([snapshots(out)[2], "--output-dir", out, "--t-end", "1"])
    assert r.returncode == 2 and "ex.output00003.bin" in r.stderr, r.stderr
    # --overwrite with an earlier end: the old series goes first, no stale higher-numbered snapshot
    t3 = float(tf.read(snapshots(out)[3], mmap=False)["time/t"])
    r = run([inp, "--output-dir", out, "--overwrite", "--t-end", repr(t3)])
    assert r.returncode == 0, r.stderr
    assert [os.path.basename(q) for q in snapshots(out)] == [f"ex.output{i:05d}.bin" for i in range(4)]
    assert status_of(out, "ex")["last_file"] == snapshots(out)[-1]
    # --continue with a later end carries the series on from its newest snapshot
    r = run([inp, "--output-dir", out, "--continue", "--t-end", repr(2 * t3)])
    assert r.returncode == 0, r.stderr
    assert [os.path.basename(q) for q in snapshots(out)] == [f"ex.output{i:05d}.bin" for i in range(7)]
    r = run([inp, "--output-dir", out, "--continue", "--overwrite"])
    assert r.returncode != 0 and "--continue excludes --overwrite" in r.stderr, r.stderr  # one or the other
