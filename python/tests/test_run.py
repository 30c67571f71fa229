"""tillsim.run: calling the program, its errors, continuing a run."""
import os

import numpy as np
import pytest

import tillsim.format as tf
from tillsim.builder import Simulation
from tillsim.run import RunError, continue_run, find_tillsim, last_snapshot, read_status, run, snapshot_paths


def _exe():
    exe = os.environ.get("TILLSIM_BIN")
    if not exe or not os.path.exists(exe):
        pytest.skip("TILLSIM_BIN is not set (ctest sets it)")
    return exe


def _sim(name="r"):
    sim = Simulation(name)
    sim.set_domain(length=(0.1, 0.1, 0.1))
    sim.add_random_grains(6, radius_mean=0.01, seed=4)
    sim.set_time(t_end=0.002, file_dt=0.001)
    return sim


def test_bad_file_raises_with_the_programs_message(tmp_path):
    exe = _exe()
    bad = tmp_path / "bad.bin"
    bad.write_bytes(b"not a tillsim file at all, just bytes" * 4)
    with pytest.raises(RunError) as e:
        run(bad, backend="cpu", tillsim=exe, output_dir=tmp_path / "out", quiet=True)
    assert e.value.returncode == 2
    assert "not a tillsim file" in str(e.value) and "fix the input" in str(e.value)


def test_argument_checks(tmp_path):
    with pytest.raises(FileNotFoundError, match="^input_path"):
        run(tmp_path / "missing.bin", tillsim=_exe())
    with pytest.raises(ValueError, match="^backend"):
        run(tmp_path / "missing.bin", backend="gpu")
    with pytest.raises(FileNotFoundError):
        find_tillsim(str(tmp_path / "no-such-program"))
    with pytest.raises(FileNotFoundError, match="^name: no snapshots"):
        last_snapshot("nothing", tmp_path)


def test_run_streams_progress_and_continues(tmp_path, capfd):
    exe = _exe()
    os.chdir(tmp_path)
    path = _sim().write()
    snaps = run(path, backend="cpu", tillsim=exe, threads=1)
    assert [os.path.basename(p) for p in snaps] == [f"r.output0000{i}.bin" for i in range(3)]
    err = capfd.readouterr().err
    assert "tillsim: finished (t_end)" in err  # the program's end summary reached our stderr
    more = continue_run("r", t_end=0.004, backend="cpu", tillsim=exe, quiet=True)
    assert len(more) == 5 and more == snapshot_paths("r")
    assert float(tf.read(more[-1])["time/t"]) == pytest.approx(0.004, abs=2e-4)
    assert np.all(np.isfinite(tf.read(more[-1])["grains/x"]))
    assert capfd.readouterr().err == ""  # quiet
    st = read_status("r")  # the status file of the last run: where it stands, which backend ran
    assert st["state"] == "finished (t_end)" and st["backend"] == "cpu" and st["last_file"] == more[-1]
    assert int(st["step"]) == int(tf.read(more[-1])["time/step"])
    assert read_status("no-such-run") is None


def test_t_end_means_what_it_means_to_the_program(tmp_path):
    """run(t_end=...) passes any end time the program takes to it: 0 on a fresh input is the
    program's one-line refusal (exit 2, naming --t-end), the snapshot's own time a finished run."""
    exe = _exe()
    os.chdir(tmp_path)
    path = _sim("te").write()
    with pytest.raises(RunError) as e:
        run(path, backend="cpu", tillsim=exe, quiet=True, t_end=0)
    assert e.value.returncode == 2 and "--t-end 0 s" in str(e.value) and "later --t-end" in str(e.value)
    assert snapshot_paths("te") == []  # refused before anything was written
    snaps = run(path, backend="cpu", tillsim=exe, quiet=True, threads=1)
    t_last = float(tf.read(snaps[-1])["time/t"])
    again = run(snaps[-1], backend="cpu", tillsim=exe, quiet=True, t_end=t_last)  # at its end: nothing to do
    assert again == snaps
    assert read_status("te")["state"] == "finished (t_end)"
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="^t_end"):
            run(path, backend="cpu", tillsim=exe, quiet=True, t_end=bad)


def test_simulation_run_writes_and_runs(tmp_path):
    exe = _exe()
    os.chdir(tmp_path)
    snaps = _sim("sr").run(backend="cpu", tillsim=exe, quiet=True, threads=1)
    assert os.path.exists("input/sr.bin") and len(snaps) == 3 and snaps[-1] == os.path.join("output", "sr.output00002.bin")


def test_run_command_passes_the_neighbour_list():
    """neighbour_list= and skin= become the CPU backend's --neighbour-list and --skin; a name the
    program does not know, a skin outside (0, 1] or a skin without the Verlet list (which the
    program would take and ignore) are refused before any command is built."""
    from tillsim.run import run_command
    cmd = run_command("t", "input/x.bin", backend="cpu", neighbour_list="verlet", skin=0.25)
    i = cmd.index("--neighbour-list")
    assert cmd[i + 1] == "verlet" and cmd[cmd.index("--skin") + 1] == "0.25"
    cells = run_command("t", ["a.bin", "b.bin"], neighbour_list="cells")
    assert cells[cells.index("--neighbour-list") + 1] == "cells" and "--skin" not in cells
    plain = run_command("t", "input/x.bin")
    assert "--neighbour-list" not in plain and "--skin" not in plain  # the program's default (cells)
    with pytest.raises(ValueError, match="^neighbour_list must be 'cells' or 'verlet', not 'octree'"):
        run_command("t", "input/x.bin", neighbour_list="octree")
    for bad in (0.0, -0.1, 1.5, float("nan"), True, "0.2"):
        with pytest.raises(ValueError, match=r"^skin must be a fraction of the largest grain diameter in \(0, 1\]"):
            run_command("t", "input/x.bin", neighbour_list="verlet", skin=bad)
    for nl in (None, "cells"):
        with pytest.raises(ValueError, match="^skin: the skin belongs to the Verlet list: add neighbour_list='verlet'"):
            run_command("t", "input/x.bin", neighbour_list=nl, skin=0.2)


def test_run_and_run_ensemble_take_the_neighbour_list(tmp_path, capfd):
    """run() and run_ensemble() hand neighbour_list/skin to the program: its start line names the
    Verlet list and the skin, and the snapshots are those of the cell walk's run within round-off."""
    from tillsim.run import run_ensemble
    exe = _exe()
    os.chdir(tmp_path)
    a, b = _sim("va").write(), _sim("vb").write()
    snaps = run(a, backend="cpu", tillsim=exe, threads=1, neighbour_list="verlet", skin=0.3)
    assert "Verlet list with a skin of 0.3 of the largest diameter" in capfd.readouterr().err
    assert run_ensemble([b], backend="cpu", tillsim=exe, threads=1, neighbour_list="cells", output_dir="cells") == 0
    assert "Verlet" not in capfd.readouterr().err
    x_verlet = tf.read(snaps[-1])["grains/x"]
    x_cells = tf.read(last_snapshot("vb", "cells"))["grains/x"]
    np.testing.assert_allclose(x_verlet, x_cells, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="^skin"):
        run_ensemble([a], backend="cpu", tillsim=exe, skin=0.2)


def test_threads_with_the_cuda_backend_are_refused(tmp_path):
    """threads= sets the CPU backend's OpenMP threads: with backend='cuda' (which the program refuses
    in one line) it is refused before the program is looked for; 'auto' may run the CPU backend."""
    from tillsim.run import run_ensemble
    os.chdir(tmp_path)
    a = _sim("tc").write()
    for call in (run, lambda *p, **k: run_ensemble([p[0]], **k)):
        with pytest.raises(ValueError, match="^threads: the CPU backend's OpenMP threads; backend='cuda'"):
            call(a, backend="cuda", tillsim="/nonexistent/tillsim", threads=2)
