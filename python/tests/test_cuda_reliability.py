"""Crash safety of `tillsim run` on the CUDA backend: what the CPU cases of test_crash_safety.py
hold, on a card with CUDA graphs replaying (the default). A SIGTERM in the middle of the replays
ends the run with a final snapshot and "stopped (signal)"; a SIGKILL leaves the newest snapshot
whole and `--continue` reaches the uninterrupted run's bits; a `--max-wall` stop continues to the
same bits; two processes sharing one card each give the bits of their run alone.

Skipped, with the reason, where the program has no CUDA backend or the machine shows no card."""
import glob
import os
import shutil
import signal
import subprocess
import time

import numpy as np
import pytest

import tillsim.format as tf
from tillsim.builder import Simulation

BIN = os.environ.get("TILLSIM_BIN")


def _cuda_reason():
    """Why these tests cannot run here (None when they can)."""
    if not BIN or not os.path.exists(BIN):
        return "TILLSIM_BIN (the tillsim program) not set"
    version = subprocess.run([BIN, "--version"], capture_output=True, text=True).stdout
    if "CUDA backend on" not in version:
        return f"this tillsim has no CUDA backend ({version.strip()})"
    smi = shutil.which("nvidia-smi")
    if not smi or "GPU" not in subprocess.run([smi, "-L"], capture_output=True, text=True).stdout:
        return "no CUDA device on this machine (nvidia-smi -L lists none)"
    return None


REASON = _cuda_reason()
pytestmark = pytest.mark.skipif(REASON is not None, reason=REASON or "")


def make_input(tmp_path, name, snapshots=12, file_steps=20000, grains=3000):
    """A bed settling under gravity: every step does contacts and walls; enough steps between
    snapshots that a signal lands during the graph replays, not between them."""
    sim = Simulation(name)
    sim.set_domain(length=(0.4, 0.4, 0.6), periodic=(True, True))
    sim.add_random_grains(grains, radius_mean=0.01, radius_rel_std=0.1, seed=11)
    sim.set_material(E=7e8, mu=0.5, rho_s=2600.0)
    sim.set_bottom_wall(True)
    dt = 0.07 * sim.critical_dt()
    sim.set_time(t_end=snapshots * file_steps * dt, file_dt=file_steps * dt, dt=dt)
    path = str(tmp_path / f"{name}.bin")
    sim.write(path)
    return path


def run_args(inp, out, *more):
    return [BIN, "run", inp, "--backend", "cuda", "--quiet", "--output-dir", out, *more]


def snapshots(out):
    return sorted(glob.glob(os.path.join(out, "*.output?????.bin")))


def same_bytes(a, b, ignore=("time/t_end",)):
    sa, sb = tf.read(a, mmap=False), tf.read(b, mmap=False)
    assert sorted(sa) == sorted(sb)
    for k in sa:
        if k not in ignore:
            assert np.asarray(sa[k]).tobytes() == np.asarray(sb[k]).tobytes(), f"{a}: section {k} differs from {b}"


def status(out, name):
    from tillsim.run import read_status
    return read_status(name, out)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The uninterrupted run of the input the tests interrupt."""
    d = tmp_path_factory.mktemp("ref")
    inp = make_input(d, "gk")
    out = str(d / "out")
    r = subprocess.run(run_args(inp, out), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return inp, snapshots(out)


def wait_for_snapshots(out, k, p, timeout=120.0):
    deadline = time.monotonic() + timeout
    while len(snapshots(out)) < k:
        assert p.poll() is None, f"the run ended (exit {p.returncode}) before snapshot {k - 1}"
        assert time.monotonic() < deadline, f"no snapshot {k - 1} within {timeout} s"
        time.sleep(0.005)


def test_sigterm_during_the_graph_replays_stops_with_a_final_snapshot_that_continues(reference, tmp_path):
    inp, ref = reference
    out = str(tmp_path / "out")
    p = subprocess.Popen(run_args(inp, out), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wait_for_snapshots(out, 3, p)
    time.sleep(0.02)  # into the replays between snapshots 2 and 3
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 128 + signal.SIGTERM, err
    st = status(out, "gk")
    assert st["state"] == "stopped (signal)" and st["backend"] == "cuda", st
    final = snapshots(out)[-1]
    assert st["last_file"] == final
    s = tf.read(final, mmap=False)
    assert int(s["time/step"]) == int(st["step"]) > 0 and float(s["time/t"]) < float(s["time/t_end"])
    assert not glob.glob(os.path.join(out, "*.tmp"))
    r = subprocess.run(run_args(inp, out, "--continue"), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    # The signal's snapshot is one more, off the schedule (so the file index is one ahead); the
    # run ends in the reference's bits.
    assert len(snapshots(out)) == len(ref) + 1
    same_bytes(snapshots(out)[-1], ref[-1], ignore=("time/t_end", "time/file_index"))


def test_sigkill_then_continue_gives_the_uninterrupted_bits(reference, tmp_path):
    inp, ref = reference
    out = str(tmp_path / "out")
    p = subprocess.Popen(run_args(inp, out), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wait_for_snapshots(out, 4, p)
    p.send_signal(signal.SIGKILL)
    p.communicate(timeout=60)
    assert p.returncode == -signal.SIGKILL
    for q in snapshots(out):
        tf.read(q, mmap=False)  # every complete name reads back
    r = subprocess.run(run_args(inp, out, "--continue"), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert [os.path.basename(q) for q in snapshots(out)] == [os.path.basename(q) for q in ref]
    for a, b in zip(snapshots(out), ref):
        same_bytes(a, b)
    assert status(out, "gk")["state"] == "finished (t_end)"


def test_max_wall_stop_then_continue_gives_the_uninterrupted_bits(reference, tmp_path):
    inp, ref = reference
    out = str(tmp_path / "out")
    r = subprocess.run(run_args(inp, out, "--max-wall", "1.5"), capture_output=True, text=True, timeout=300)
    if r.returncode == 0:
        pytest.fail("the reference run is too short for a 1.5-s wall limit to stop it; lengthen make_input")
    assert r.returncode == 75, r.stderr
    assert status(out, "gk")["state"] == "stopped (wall limit)"
    r = subprocess.run(run_args(inp, out, "--continue"), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    same_bytes(snapshots(out)[-1], ref[-1])


def test_two_processes_on_one_card_each_give_the_bits_of_their_run_alone(reference, tmp_path):
    inp, ref = reference
    other = make_input(tmp_path, "gk2", grains=2000)
    alone = str(tmp_path / "alone")
    r = subprocess.run(run_args(other, alone), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    outs = [str(tmp_path / "a"), str(tmp_path / "b")]
    ps = [subprocess.Popen(run_args(i, o), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
          for i, o in zip((inp, other), outs)]
    for p in ps:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    for got, want in ((outs[0], ref), (outs[1], snapshots(alone))):
        assert [os.path.basename(q) for q in snapshots(got)] == [os.path.basename(q) for q in want]
        same_bytes(snapshots(got)[-1], want[-1])
