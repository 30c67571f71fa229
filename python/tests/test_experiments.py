"""The seed's two experiments end to end in --small mode on the CPU (python/experiments/)."""
import json
import os
import pathlib
import sys

import numpy as np
import pytest

EXP = pathlib.Path(__file__).resolve().parents[1] / "experiments"
sys.path.insert(0, str(EXP))  # (the tests without the tillsim program import the scripts too)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    exe = os.environ.get("TILLSIM_BIN")
    if not exe or not os.path.exists(exe):
        pytest.skip("TILLSIM_BIN is not set (ctest sets it): the experiments need the tillsim program")
    cwd = os.getcwd()
    d = tmp_path_factory.mktemp("experiments")
    yield d, exe
    os.chdir(cwd)


@pytest.fixture(scope="module")
def small_run(workdir):
    """The whole --small shear-margin experiment (settle, consolidate, shear, plots) in the module's
    work dir, run once for every test that reads its files: (work dir, tillsim, files it made)."""
    d, exe = workdir
    import shear_margin
    out = shear_margin.main(["--small", "--backend", "cpu", "--threads", "1", "--quiet", "--tillsim", exe,
                             "--workdir", str(d)])
    return d, exe, out


def test_shear_margin_small(small_run):
    d, exe, out = small_run
    import shear_margin
    names = {os.path.basename(p) for p in out}
    for stem in ("fig2", "stress_strain", "porosity_time", "profiles"):
        assert f"shear_margin_small-{stem}.png" in names and f"shear_margin_small-{stem}.pdf" in names
    summ = json.load(open(d / "output" / "figures" / "shear_margin_small-summary.json"))
    assert summ["fluid"] is True and summ["grains"] == 300 and summ["consolidated_with_fluid"] is True
    # the shear velocity was chosen quasi-static (I = 5e-4 at the one-diameter ramp), and the measured
    # inertia number of the mean flow is below 1e-3 (computed from the run's parameters)
    inr = summ["inertia"]
    c = shear_margin.config(True)
    d_mean = inr["mean_diameter_m"]
    assert inr["inertia_number_estimate"] == pytest.approx(5e-4, rel=1e-9)
    # V_sh = I / (ramp gradient 1/d_ramp * d * sqrt(rho_s / N)), the ramp one nominal diameter wide
    assert summ["shear_velocity_m_s"] == pytest.approx(5e-4 * c["d"] / (d_mean * np.sqrt(2600.0 / 1e4)), rel=1e-9)
    assert inr["quasi_static"] is True and 0 < inr["inertia_number"] < 1e-3
    assert inr["confining_stress_Pa"] == c["N"] and inr["snapshots"] == summ["mean_over_snapshots"]
    assert "darcy_flux_margin" not in summ  # no gradient imposed
    # the shear stage's top wall is frictionless, and the summary says so beside the two frictions
    assert summ["top_wall_mu"] == 0.0 and np.isfinite(summ["friction_driven_mean"] + summ["friction_base_mean"])
    import tillsim.format as tf
    assert float(tf.read(shear_margin.snapshot_paths("shear_margin_small-shear")[-1])["walls/top/mu"]) == 0.0
    assert 0 < summ["shear_zone_thickness_m"] <= 0.2
    assert 0 <= summ["porosity_contrast"] < 0.5
    h = summ["critical_state_windows"]
    assert 0 <= h["passed"] <= h["tested"] and len(h["passed_at"]) == h["passed"]


def test_the_consolidated_fluid_state_carries_into_the_shear(small_run):
    """The small run consolidates with the pore-pressure grid; the shear input holds the consolidated
    snapshot's pressure, porosity and grid bit for bit (no buoyancy or pressure switched on at the
    start of shearing)."""
    d, _, _ = small_run
    import tillsim.format as tf
    from tillsim.run import last_snapshot
    os_cwd = os.getcwd()
    os.chdir(d)
    try:
        cons = tf.read(last_snapshot("shear_margin_small-consolidate"))
    finally:
        os.chdir(os_cwd)
    shear = tf.read(str(d / "input" / "shear_margin_small-shear.bin"))
    assert int(cons["fluid/enabled"]) == 1 and float(cons["time/t"]) > 0
    for k in ("fluid/grid", "domain/length", "fluid/pressure", "fluid/porosity", "fluid/dphi_dt", "fluid/grain_force"):
        np.testing.assert_array_equal(shear[k], cons[k], err_msg=k)
    assert np.any(cons["fluid/pressure"] != 0)  # a solved field, not the initial p_top


def test_shear_margin_driven_grains_never_meet(small_run):
    """Driven grains of different prescribed v_x are more than a contact apart in y (periodic)."""
    d, exe, _ = small_run
    import shear_margin
    import numpy as np
    import tillsim.format as tf
    s = tf.read(str(d / "input" / "shear_margin_small-shear.bin"))
    c = shear_margin.config(True)
    driven = (s["grains/flags"] & shear_margin.FLAG_DRIVEN) != 0
    y, r = s["grains/x"][driven, 1], s["grains/radius"][driven]
    vx = np.interp(y, s["profile/y"], s["profile/vx"])
    v_sh = shear_margin.shear_velocity(s)
    assert driven.sum() > 20 and set(np.round(vx, 12)) == {0.0, round(v_sh, 12)}
    fast, slow = vx > 0, vx == 0
    dy = np.abs(y[fast][:, None] - y[slow][None, :])
    dy = np.minimum(dy, c["Ly"] - dy)
    assert np.all(dy > r[fast][:, None] + r[slow][None, :])
    assert not shear_margin.near_discontinuity(c, y).any()


def restored_workdir(d, w):
    """A work dir w holding only the consolidated packing of the small run in d (as a run continued
    on another machine starts from)."""
    import shutil
    from tillsim.run import snapshot_paths
    cons = snapshot_paths("shear_margin_small-consolidate", str(d / "output"))
    assert cons, "the small run left no consolidated packing"
    (w / "output").mkdir(parents=True)
    shutil.copy(cons[-1], w / "output")
    return w


def small_run_args(exe, w, *extra):
    return ["--small", "--backend", "cpu", "--threads", "1", "--quiet", "--tillsim", exe, "--workdir", str(w),
            "--stage", "run", *extra]


def test_shear_margin_from_a_restored_packing(small_run, tmp_path):
    """A work dir holding only the consolidated snapshot (as a run continued on another
    machine starts from) shears without settling again."""
    d, exe, _ = small_run
    import shear_margin
    from tillsim.run import snapshot_paths
    w = restored_workdir(d, tmp_path / "restored")
    shear_margin.main(small_run_args(exe, w, "--resume", "--t-shear", "0.05"))
    assert len(snapshot_paths("shear_margin_small-shear", str(w / "output"))) == 2  # t = 0 and 0.05 s
    assert not snapshot_paths("shear_margin_small-settle", str(w / "output"))


def test_shear_margin_resume(small_run, tmp_path):
    """--resume continues the shear stage from its newest snapshot (a run in chunks); wall times add up."""
    import shutil
    src, exe, _ = small_run
    d = tmp_path / "resumed"  # a copy: the small run's files stay as the other tests expect them
    shutil.copytree(src, d)
    import shear_margin
    from tillsim.run import read_status, snapshot_paths
    import tillsim.format as tf
    out_dir = str(d / "output")
    assert snapshot_paths("shear_margin_small-shear", out_dir)
    before = snapshot_paths("shear_margin_small-shear", out_dir)
    t_before = float(tf.read(before[-1])["time/t"])
    times = d / "output" / "figures" / "shear_margin_small-wall_time.json"
    w_before = json.load(open(times))
    # as if the earlier chunks had run on a GPU (a json of the old form, without the split by backend)
    w_before = dict(w_before, backend="cuda", wall_time_shear_s=5.0)
    w_before.pop("wall_time_shear_s_by_backend", None)
    json.dump(w_before, open(times, "w"))
    # --backend auto: the seconds count under the backend that ran (the status file names it)
    shear_margin.main(["--small", "--backend", "auto", "--threads", "1", "--quiet", "--tillsim", exe,
                       "--workdir", str(d), "--stage", "run", "--resume", "--t-shear", str(t_before + 0.1)])
    after = snapshot_paths("shear_margin_small-shear", out_dir)
    assert after[:len(before)] == before and len(after) == len(before) + 2  # file_dt 0.05 s
    last = tf.read(after[-1])
    t, dt = float(last["time/t"]), float(last["time/t"]) / int(last["time/step"])  # the run ends within a step
    assert t_before + 0.1 <= t < t_before + 0.1 + 1.01 * dt
    w = json.load(open(times))
    assert w["shear_chunks"] == w_before.get("shear_chunks", 1) + 1
    assert w["wall_time_shear_s"] > w_before["wall_time_shear_s"]
    by = w["wall_time_shear_s_by_backend"]  # the GPU's seconds stay apart from this CPU chunk's
    ran = read_status("shear_margin_small-shear", out_dir)["backend"]
    assert ran in ("cpu", "cuda") and w["backend"] == ran
    if ran == "cpu":  # (a machine with a GPU would add to the "cuda" seconds)
        assert set(by) == {"cuda", "cpu"} and by["cuda"] == 5.0 and by["cpu"] > 0
    assert sum(by.values()) == pytest.approx(w["wall_time_shear_s"], abs=0.11)


def test_shear_margin_until_critical(small_run, tmp_path):
    """--until-critical shears in chunks of critical_check s (exact restarts: the same grains as the
    one-piece run of test_shear_margin_small) and ends on the critical-state test or at t_shear."""
    d, exe, _ = small_run
    import shear_margin
    import tillsim.format as tf
    from tillsim.run import snapshot_paths
    one_piece = snapshot_paths("shear_margin_small-shear", str(d / "output"))
    assert len(one_piece) > 5
    w = restored_workdir(d, tmp_path / "critical")
    shear_margin.main(small_run_args(exe, w, "--until-critical"))
    c = shear_margin.config(True)
    chunked = snapshot_paths("shear_margin_small-shear", str(w / "output"))
    a, b = tf.read(chunked[5]), tf.read(one_piece[5])  # t = 0.25 s, after the chunk ends at 0.1 and 0.2 s
    assert float(a["time/t"]) == float(b["time/t"]) and int(a["time/step"]) == int(b["time/step"])
    np.testing.assert_array_equal(a["grains/x"], b["grains/x"])
    np.testing.assert_array_equal(a["grains/velocity"], b["grains/velocity"])
    info = json.load(open(w / "output" / "figures" / "shear_margin_small-wall_time.json"))
    verdict = info["critical_state_test"]
    t_last = float(tf.read(chunked[-1])["time/t"])
    assert verdict["t"] == t_last
    assert verdict["window_snapshots"] == 5  # 0.2 s of snapshots 0.05 s apart, tested at 0.6 s at the latest
    if info["shear_stop"] == "critical state":
        assert verdict["critical"] and verdict["window_snapshots"] >= 5
        assert verdict["friction_driven"]["steady"] and verdict["bulk_porosity"]["steady"]
        assert c["critical_after"] + c["critical_window"] - 0.5 * c["shear_file_dt"] <= t_last < c["t_shear"]
    else:
        assert info["shear_stop"] == "t_shear" and t_last >= c["t_shear"] and not verdict["critical"]
    # the series record keeps rows of snapshots that are gone (a chunked run on another machine)
    series = w / "output" / "figures" / "shear_margin_small-shear_series.json"
    rows = json.load(open(series))
    assert [r["t"] for r in rows] == [float(tf.read(p)["time/t"]) for p in chunked]
    assert all(r["bulk_porosity"] > 0.3 and r["normal_stress"] > 0 for r in rows[1:])
    os.remove(chunked[3])
    shear_margin.record_shear_series(c, "shear_margin_small-shear", str(series))
    assert json.load(open(series)) == rows
    # the verdict is the test's on the record
    assert shear_margin.critical_state(c, rows) == verdict
    # resuming a finished shear runs nothing (tillsim refuses a t_end before the snapshot's time)
    for extra in ([], ["--until-critical"]):
        shear_margin.main(small_run_args(exe, w, "--resume", *extra))
        assert snapshot_paths("shear_margin_small-shear", str(w / "output")) == [p for p in chunked if os.path.exists(p)]


def test_shear_margin_stops_at_the_critical_state(small_run, tmp_path, monkeypatch):
    """The chunk loop ends when the test says critical (here: a stand-in test, critical from 0.2 s),
    and a resumed run that had reached it runs no further chunk."""
    d, exe, _ = small_run
    import shear_margin
    from tillsim.run import snapshot_paths
    w = restored_workdir(d, tmp_path / "stops")
    calls = []
    monkeypatch.setattr(shear_margin, "critical_state",
                        lambda c, rows: calls.append(len(rows)) or dict(t=rows[-1]["t"] if rows else 0.0,
                                                                         critical=bool(rows) and rows[-1]["t"] >= 0.2))
    args = small_run_args(exe, w, "--until-critical")
    shear_margin.main(args)
    snaps = snapshot_paths("shear_margin_small-shear", str(w / "output"))
    assert len(snaps) == 5  # t = 0 ... 0.2 s, files 0.05 s apart; chunks end at 0.1 and 0.2 s
    info = json.load(open(w / "output" / "figures" / "shear_margin_small-wall_time.json"))
    assert info["shear_stop"] == "critical state" and info["critical_state_test"]["critical"]
    assert calls == [0, 3, 5]  # before the first chunk (no record yet), after each chunk
    shear_margin.main(args + ["--resume"])
    assert snapshot_paths("shear_margin_small-shear", str(w / "output")) == snaps


def test_a_new_shear_does_not_overwrite_an_earlier_one(tmp_path, monkeypatch):
    import shear_margin
    monkeypatch.chdir(tmp_path)
    (tmp_path / "output").mkdir()
    snaps = [tmp_path / "output" / f"x-shear.output{k:05d}.bin" for k in range(3)]
    for p in snaps:
        p.write_bytes(b"completed output")
    with pytest.raises(SystemExit, match=r"3 snapshots of an earlier shear stage .*--resume.*--fresh"):
        shear_margin.earlier_shear("x-shear", resume=False, fresh=False)
    assert all(p.read_bytes() == b"completed output" for p in snaps)
    shear_margin.earlier_shear("x-shear", resume=True, fresh=False)  # continuing it: fine
    assert all(p.exists() for p in snaps)
    shear_margin.earlier_shear("x-shear", resume=False, fresh=True)  # asked for: deleted
    assert not any(p.exists() for p in snaps)
    shear_margin.earlier_shear("x-shear", resume=False, fresh=False)  # nothing there: fine
    snaps[0].write_bytes(b"completed output")
    with pytest.raises(SystemExit, match=r"^pressure_gradient: .*1 snapshots.*another --workdir"):
        shear_margin.earlier_shear("x-shear", False, False, prog="pressure_gradient",
                                   fix="start again with --fresh (which deletes them) or use another --workdir")
    shear_margin.earlier_shear("x-shear", resume=False, fresh=True)
    assert not snaps[0].exists()


def test_a_new_shear_starts_a_new_record(small_run, tmp_path):
    """The shear-series record of an earlier shear stage does not survive into a new one."""
    d, exe, _ = small_run
    import shear_margin
    w = restored_workdir(d, tmp_path / "record")
    series = w / "output" / "figures" / "shear_margin_small-shear_series.json"
    series.parent.mkdir(parents=True)
    series.write_text(json.dumps([dict(t=99.0, strain=1.0, friction_driven=0.5, friction_base=0.3,
                                       normal_stress=1e4, bulk_porosity=0.4)]))
    shear_margin.main(small_run_args(exe, w, "--t-shear", "0.05"))
    assert [round(r["t"], 2) for r in json.load(open(series))] == [0.0, 0.05]


def _rows(t, friction, porosity):
    return [dict(t=float(a), friction_driven=float(b), bulk_porosity=float(p)) for a, b, p in zip(t, friction, porosity)]


def test_critical_state_on_synthetic_records():
    import shear_margin
    c = shear_margin.config(False)  # window 2.5 s after 2 s, snapshots 0.25 s apart
    rng = np.random.default_rng(3)
    t = np.arange(0, 24) * 0.25 + 1e-4  # to 5.75 s
    noise = rng.normal(0, 0.03, t.size)
    phi = 0.4136 + rng.normal(0, 1e-4, t.size)
    v = shear_margin.critical_state(c, _rows(t, 0.84 + noise, phi))
    assert v["critical"] and v["window_snapshots"] == 11 and v["window_s"] == pytest.approx(2.5)
    # a friction drift of 0.2 over the window (24 % of the mean): not critical, though porosity is
    ramp = 0.84 + 0.08 * (t - t[-1]) + noise
    v = shear_margin.critical_state(c, _rows(t, ramp, phi))
    assert not v["critical"] and not v["friction_driven"]["steady"] and v["bulk_porosity"]["steady"]
    # a small but exact drift (within the noise-free error bars, beyond the 10 % tolerance): not critical
    v = shear_margin.critical_state(c, _rows(t, 0.84 + 0.05 * t, phi))
    assert not v["friction_driven"]["drift_within_tolerance"] and not v["critical"]
    # porosity still dilating by 1e-3 over the window: not critical
    v = shear_margin.critical_state(c, _rows(t, 0.84 + noise, phi + 4e-4 * t))
    assert not v["bulk_porosity"]["steady"] and not v["critical"]
    # too early (the last row before critical_after + critical_window), too few rows, too short a span
    assert shear_margin.critical_state(c, _rows(t[:17], 0.84 + noise[:17], phi[:17]))["critical"] is False
    sparse = [0, 10, 23]
    assert shear_margin.critical_state(c, _rows(t[sparse], [0.8] * 3, [0.41] * 3)) == dict(t=t[23], critical=False)
    restored = list(range(19, 24))  # 5 rows over 1 s only (a record that lost the older rows)
    assert "window_s" not in shear_margin.critical_state(c, _rows(t[restored], noise[restored] + 0.84, phi[restored]))
    # friction NaN in the window (no driven grains in the band): not critical, no exception
    nan = 0.84 + noise
    nan[-11:] = np.nan
    v = shear_margin.critical_state(c, _rows(t, nan, phi))
    assert not v["critical"] and "error" in v["friction_driven"]
    assert shear_margin._report(v).startswith("not testable (friction: ") and "porosity" not in shear_margin._report(v)
    assert shear_margin._report(dict(t=0.0, critical=False)) == "too early to test"
    assert shear_margin.critical_state(c, []) == dict(t=0.0, critical=False)


def test_critical_state_history_is_the_test_at_every_row():
    """The rolling test counts the windows the --until-critical test passes: all of them on a steady
    record, none on a drifting one, only some on one whose mean swings slower than the window."""
    import shear_margin
    c = shear_margin.config(False)  # window 2.5 s after 2 s, snapshots 0.25 s apart
    rng = np.random.default_rng(5)
    t = np.arange(0, 81) * 0.25 + 1e-4  # to 20 s; tested from 4.5 s on: 63 windows
    phi = 0.4125 + rng.normal(0, 5e-5, t.size)
    steady = shear_margin.critical_state_history(c, _rows(t, 0.9 + rng.normal(0, 0.01, t.size), phi))
    # white noise: each quantity's 2-sigma drift test (9 degrees of freedom) fails ~8 % of windows
    assert steady["tested"] == 63 and steady["passed"] >= 0.75 * 63
    drifting = shear_margin.critical_state_history(c, _rows(t, 0.5 + 0.05 * t, phi))
    assert drifting == dict(tested=63, passed=0, passed_at=[])
    # friction swinging by +-0.1 with a 10-s period: steady only near the swing's turning points
    swing = _rows(t, 0.9 + 0.1 * np.sin(2 * np.pi * t / 10) + rng.normal(0, 0.01, t.size), phi)
    h = shear_margin.critical_state_history(c, swing)
    assert 0 < h["passed"] < 0.5 * h["tested"] and h["tested"] == 63
    assert h["passed_at"] == [round(r["t"], 4) for i, r in enumerate(swing)
                              if shear_margin.critical_state(c, swing[:i + 1])["critical"]]
    assert shear_margin.critical_state_history(c, []) == dict(tested=0, passed=0, passed_at=[])


def test_critical_window_option(tmp_path, capsys):
    """--critical-window sets the test's window (a longer one for slow fluctuations); nonsense is an
    argparse error naming the option, before anything runs."""
    import shear_margin
    for bad in ("0", "-1", "nan"):
        with pytest.raises(SystemExit):
            shear_margin.main(["--critical-window", bad, "--workdir", str(tmp_path / "w"), "--stage", "plots"])
        assert "--critical-window" in capsys.readouterr().err
    assert not (tmp_path / "w").exists()
    c = shear_margin.config(False, critical_window=10.0)
    assert c["critical_window"] == 10.0 and shear_margin.config(False)["critical_window"] == 2.5
    t = np.arange(0, 81) * 0.25 + 1e-4
    rows = _rows(t, 0.9 + 0.0 * t, 0.4125 + 0.0 * t)
    assert shear_margin.critical_state(c, rows)["window_snapshots"] == 41  # 10-20 s


def test_pressure_gradient_small(small_run, monkeypatch):
    # Shears the consolidated packing of the small shear-margin run for 0.1 s (3 snapshots): the
    # mobilisation of eq. 6 follows the imposed gradient at once, so a longer shear adds no claim.
    d, exe, _ = small_run
    import pressure_gradient
    out = pressure_gradient.main(["--small", "--backend", "cpu", "--threads", "1", "--quiet", "--tillsim", exe,
                                  "--workdir", str(d), "--gradients", "0,30000", "--t-shear", "0.1"])
    names = {os.path.basename(p) for p in out}
    assert {"pressure_gradient_small-fig3.png", "pressure_gradient_small-fig3.pdf",
            "pressure_gradient_small-table.txt"} <= names
    rows = json.load(open(d / "output" / "figures" / "pressure_gradient_small-table.json"))
    assert [r["gradient_magnitude"] for r in rows] == [0.0, 30000.0]
    assert all(r["fluid"] for r in rows)
    # eq. 6: the large gradient mobilises more grains than none
    assert rows[1]["mobilised_fraction_last"] > rows[0]["mobilised_fraction_last"]
    lines = open(d / "output" / "figures" / "pressure_gradient_small-table.txt").read().splitlines()
    assert lines[1].startswith("gradient_magnitude") and len(lines) == 4
    # run again in the same work dir: refused, the completed runs are kept
    with pytest.raises(SystemExit, match="earlier shear stage.*--resume"):
        pressure_gradient.main(["--small", "--backend", "cpu", "--threads", "1", "--quiet", "--tillsim", exe,
                                "--workdir", str(d), "--gradients", "0,30000", "--t-shear", "0.1"])
    assert json.load(open(d / "output" / "figures" / "pressure_gradient_small-table.json")) == rows
    # --stage plots makes the table and figures again from the snapshots, running nothing
    for p in out:
        os.remove(p)
    import tillsim.run as tr

    def no_program(*a, **k):
        raise AssertionError(f"--stage plots ran a program: {a}")
    monkeypatch.setattr(tr.subprocess, "Popen", no_program)
    again = pressure_gradient.main(["--small", "--workdir", str(d), "--stage", "plots"])
    assert sorted(again) == sorted(out) and all(os.path.exists(p) for p in again)
    assert json.load(open(d / "output" / "figures" / "pressure_gradient_small-table.json")) == rows


def test_shear_margin_with_a_pressure_gradient(small_run, tmp_path):
    """--gradient G imposes dp/dx = -G in the shear stage (the consolidated fluid state carried on); the
    summary reports the Darcy flux through the margin and in the far field with errors over snapshots."""
    d, exe, _ = small_run
    import shear_margin
    import tillsim.format as tf
    import tillsim.hydraulics as hy
    from tillsim.run import snapshot_paths
    w = restored_workdir(d, tmp_path / "gradient")
    from tillsim.series import Series
    shear_margin.main(small_run_args(exe, w, "--gradient", "2000", "--t-shear", "0.2"))  # (cwd: w)
    s0 = tf.read(str(w / "input" / "shear_margin_small-shear.bin"))
    assert list(s0["fluid/gradient"]) == [-2000.0, 0.0]
    summ = shear_margin.summarise(shear_margin.config(True, gradient=2000.0), Series("shear_margin_small-shear"), 0.5)
    f = summ["darcy_flux_margin"]
    assert f["gradient_Pa_per_m"] == 2000.0 and f["near_cells_y_m"] and f["far_cells_y_m"]
    assert not set(f["near_cells_y_m"]) & set(f["far_cells_y_m"])
    snaps = snapshot_paths("shear_margin_small-shear", str(w / "output"))
    crit = [tf.read(p) for p in snaps[len(snaps) - summ["mean_over_snapshots"]:]]
    _, yc, _ = shear_margin.an.fluid_cell_centres(crit[-1])
    near = np.isin(np.round(yc, 4), f["near_cells_y_m"])
    Q = np.array([hy.margin_flux(s)[1][near].mean() for s in crit])  # T |G| next to the margin, per snapshot
    assert f["imposed"]["discharge_margin_m2_s"] == pytest.approx([Q.mean(), Q.std(ddof=1) / np.sqrt(len(Q))], rel=1e-9)
    for k in ("imposed", "solved"):
        g = f[k]
        assert g["snapshots"] == len(crit) and g["discharge_far_m2_s"][0] > 0 and g["discharge_margin_m2_s"][1] >= 0
        assert g["darcy_flux_margin_m_s"][0] == pytest.approx(g["discharge_margin_m2_s"][0] / f["layer_height_m"])
        assert g["margin_over_far_field"][0] == pytest.approx(g["discharge_margin_m2_s"][0] / g["discharge_far_m2_s"][0],
                                                              rel=0.05)  # (mean of ratios against ratio of means)


def test_shear_margin_options_are_checked(small_run, tmp_path, capsys):
    d, exe, _ = small_run
    import shear_margin
    with pytest.raises(SystemExit):
        shear_margin.main(["--small", "--no-fluid", "--gradient", "100", "--workdir", str(tmp_path / "w")])
    assert "--gradient needs the pore fluid" in capsys.readouterr().err
    for bad in ("0", "-1e-3", "inf"):
        with pytest.raises(SystemExit):
            shear_margin.main(["--v-shear", bad, "--workdir", str(tmp_path / "w")])
        assert "--v-shear" in capsys.readouterr().err
    w = restored_workdir(d, tmp_path / "dry")  # a packing consolidated with the fluid, a dry one asked for
    with pytest.raises(SystemExit, match=r"^shear_margin: .* was consolidated with the pore fluid, this run asks for "
                                         r"a dry consolidation: add --fresh"):
        shear_margin.main(small_run_args(exe, w, "--dry-consolidation", "--t-shear", "0.05"))
    capsys.readouterr()
    shear_margin.main(small_run_args(exe, w, "--v-shear", "1.114e-2", "--t-shear", "0.05"))  # the seed's V_sh
    lines = [ln for ln in capsys.readouterr().err.splitlines() if "inertia number" in ln]
    assert len(lines) == 1 and lines[0].startswith("warning: shear('shear_margin_small-shear'): velocity = 0.01114 m/s")
    assert "I = 0.00567 >= 1e-3" in lines[0]


def test_base_friction_is_the_fast_bands_own():
    """The base friction of the shear-margin summary and record: the FIXED grains under the fast band
    over its own area. With a seepage drag on every FIXED grain (a pressure gradient loads the whole
    base), the whole base over the band's width would count the slow part's drag too (twice the value)."""
    import shear_margin
    from synthetic import lattice
    c = shear_margin.config(True)
    s = lattice(n=(5, 8, 7))  # y centres 0.01..0.15, the fast band 0.04..0.12; 0.1 x 0.16 x 0.14 m
    s["grains/flags"][s["grains/x"][:, 2] < 0.02] = shear_margin.tf.FLAG_FIXED
    s["grains/force"][:, 0] = np.where(s["grains/flags"] != 0, 2.0, 0.0)  # 2 N along x on each FIXED grain
    s["walls/top/force"] = np.float64(0.1 * 0.16 * 1e4)  # 10 kPa
    band = (s["grains/x"][:, 1] > 0.04) & (s["grains/x"][:, 1] < 0.12) & (s["grains/flags"] != 0)
    assert band.sum() == 20
    assert shear_margin.base_friction(c, s) == pytest.approx(20 * 2.0 / (0.1 * 0.08) / 1e4, rel=1e-12)


PG_ARGS = ["--small", "--backend", "cpu", "--threads", "1", "--quiet", "--gradients", "0,30000", "--t-shear", "0.03",
           "--stage", "run"]
PG_MEMBERS = ("pressure_gradient_small-G0", "pressure_gradient_small-G1")


@pytest.fixture(scope="module")
def pg_ensemble(small_run, tmp_path_factory):
    """The shear stage of a two-gradient study (0.03 s) from the small run's consolidated packing, in
    a work dir of its own, with the command lines of every program it started: (work dir, tillsim,
    [argument lists])."""
    d, exe, _ = small_run
    import pressure_gradient
    import tillsim.run as tr
    w = restored_workdir(d, tmp_path_factory.mktemp("pg") / "ensemble")
    started, popen = [], tr.subprocess.Popen

    def counted(cmd, *a, **k):
        started.append(list(cmd))
        return popen(cmd, *a, **k)
    mp = pytest.MonkeyPatch()
    mp.setattr(tr.subprocess, "Popen", counted)
    try:
        assert pressure_gradient.main(PG_ARGS + ["--tillsim", exe, "--workdir", str(w)]) == []
    finally:
        mp.undo()
    return w, exe, started


def test_pressure_gradient_shears_every_gradient_in_one_ensemble(pg_ensemble):
    """One tillsim process runs every gradient (a member each), and each member's snapshots are byte
    for byte those of running its gradient alone (the sequential study)."""
    import subprocess
    from tillsim.run import snapshot_paths
    w, exe, started = pg_ensemble
    assert len(started) == 1 and started[0][1] == "run"
    assert started[0][2:4] == [os.path.join("input", m + ".bin") for m in PG_MEMBERS]
    study = json.load(open(w / "output" / "pressure_gradient_small-study.json"))
    assert study["gradients"] == [0.0, 30000.0] and study["members"] == list(PG_MEMBERS)
    assert study["states"] == {m: "finished (t_end)" for m in PG_MEMBERS} and study["ensemble_runs"] == 1
    for m in PG_MEMBERS:
        subprocess.run([exe, "run", os.path.join("input", m + ".bin"), "--backend", "cpu", "--threads", "1", "--quiet",
                        "--output-dir", "alone"], cwd=w, check=True)
        ens, alone = snapshot_paths(m, str(w / "output")), snapshot_paths(m, str(w / "alone"))
        assert len(ens) == 2 and [os.path.basename(p) for p in ens] == [os.path.basename(p) for p in alone]
        for a, b in zip(ens, alone):
            assert open(a, "rb").read() == open(b, "rb").read(), (a, b)


def test_pressure_gradient_continues_after_a_wall_stop(pg_ensemble, small_run, tmp_path, capsys):
    """--max-wall stops the ensemble with exit status 75 and a snapshot of each unfinished member;
    the same command with --resume carries them on, and they end on the state of the uninterrupted
    study bit for bit.  A resume that names other gradients, or one without a study, is refused."""
    import pressure_gradient
    import tillsim.format as tf
    from tillsim.run import last_snapshot, snapshot_paths
    d, exe, _ = small_run
    ref, _, _ = pg_ensemble
    w = restored_workdir(d, tmp_path / "stopped")
    cmd = PG_ARGS + ["--tillsim", exe, "--workdir", str(w)]
    with pytest.raises(SystemExit) as e:
        pressure_gradient.main(cmd + ["--max-wall", "0.01"])
    assert e.value.code == 75
    assert "stopped at --max-wall 0.01 s" in capsys.readouterr().err
    study = json.load(open(w / "output" / "pressure_gradient_small-study.json"))
    assert "stopped (wall limit)" in study["states"].values()
    stopped = {m: len(snapshot_paths(m, str(w / "output"))) for m in PG_MEMBERS}
    assert pressure_gradient.cli(cmd + ["--resume", "--gradients", "0,1"]) == 2
    assert "--resume: --gradients [0.0, 1.0] differs from the study's [0.0, 30000.0]" in capsys.readouterr().err
    assert pressure_gradient.cli(cmd + ["--resume", "--workdir", str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pressure_gradient: --resume: ") and "run the study first" in err and len(err.splitlines()) == 1
    g1 = w / "input" / "pressure_gradient_small-G1.bin"
    good = g1.read_bytes()
    g1.write_bytes(b"not a tillsim file" * 8)  # the program refuses the ensemble before any member runs
    assert pressure_gradient.cli(cmd + ["--resume"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("pressure_gradient: tillsim refused the input (exit code 2)") and "G1.bin" in err
    assert "\n" not in err
    g1.write_bytes(good)
    assert pressure_gradient.main(cmd + ["--resume"]) == []
    study = json.load(open(w / "output" / "pressure_gradient_small-study.json"))
    assert study["states"] == {m: "finished (t_end)" for m in PG_MEMBERS} and study["ensemble_runs"] == 2
    for m in PG_MEMBERS:
        assert len(snapshot_paths(m, str(w / "output"))) >= stopped[m]  # the stopped series carried on, not redone
        a, b = tf.read(last_snapshot(m, str(w / "output"))), tf.read(last_snapshot(m, str(ref / "output")))
        assert a["time/step"] == b["time/step"]
        for k in ("time/t", "grains/x", "grains/velocity", "grains/angular_velocity", "fluid/pressure", "walls/top/z", "walls/top/vz"):
            np.testing.assert_array_equal(a[k], b[k], err_msg=f"{m} {k}")


def test_a_refusal_of_the_program_is_one_line_and_exit_status_2(tmp_path):
    """`shear_margin.py` run as a program: a refusal (here an earlier shear stage in its work dir)
    says so on one line of stderr and exits 2 (bad input), as tillsim itself does."""
    import subprocess
    out = tmp_path / "output"
    out.mkdir()
    (out / "shear_margin_small-shear.output00000.bin").write_bytes(b"completed output")
    r = subprocess.run([sys.executable, str(EXP / "shear_margin.py"), "--small", "--workdir", str(tmp_path)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("shear_margin: ") and "--fresh" in lines[0], r.stderr
