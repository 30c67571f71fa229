"""The seed's two experiments end to end in --small mode on the CPU (python/experiments/)."""
import json
import os
import pathlib
import sys

import numpy as np
import pytest

EXP = pathlib.Path(__file__).resolve().parents[1] / "experiments"


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    exe = os.environ.get("TILLSIM_BIN")
    if not exe or not os.path.exists(exe):
        pytest.skip("TILLSIM_BIN is not set (ctest sets it): the experiments need the tillsim program")
    sys.path.insert(0, str(EXP))
    cwd = os.getcwd()
    d = tmp_path_factory.mktemp("experiments")
    yield d, exe
    os.chdir(cwd)


def test_shear_margin_small(workdir):
    d, exe = workdir
    import shear_margin
    out = shear_margin.main(["--small", "--backend", "cpu", "--threads", "1", "--quiet", "--tillsim", exe,
                             "--workdir", str(d)])
    names = {os.path.basename(p) for p in out}
    for stem in ("fig2", "stress_strain", "porosity_time", "profiles"):
        assert f"shear_margin_small-{stem}.png" in names and f"shear_margin_small-{stem}.pdf" in names
    summ = json.load(open(d / "output" / "figures" / "shear_margin_small-summary.txt"))
    assert summ["fluid"] is True and summ["grains"] == 300
    assert 0 < summ["shear_zone_thickness_m"] <= 0.2
    assert 0 <= summ["porosity_contrast"] < 0.5


def test_shear_margin_driven_grains_never_meet(workdir):
    """Driven grains of different prescribed v_x are more than a contact apart in y (periodic)."""
    d, exe = workdir
    import shear_margin
    import numpy as np
    import tillsim.format as tf
    path = d / "input" / "shear_margin_small-shear.bin"
    if not path.exists():
        pytest.skip("needs the shear input of test_shear_margin_small")
    s = tf.read(str(path))
    c = shear_margin.config(True)
    driven = (s["grains/flags"] & shear_margin.FLAG_DRIVEN) != 0
    y, r = s["grains/x"][driven, 1], s["grains/radius"][driven]
    vx = np.interp(y, s["profile/y"], s["profile/vx"])
    assert driven.sum() > 20 and set(np.round(vx, 12)) == {0.0, round(shear_margin.V_SH, 12)}
    fast, slow = vx > 0, vx == 0
    dy = np.abs(y[fast][:, None] - y[slow][None, :])
    dy = np.minimum(dy, c["Ly"] - dy)
    assert np.all(dy > r[fast][:, None] + r[slow][None, :])
    assert not shear_margin.near_discontinuity(c, y).any()


def test_shear_margin_from_a_restored_packing(workdir, tmp_path):
    """A work dir holding only the consolidated snapshot (as tools/gpu-shear-margin restores one
    from .sm-state on a fresh machine) shears without settling again."""
    d, exe = workdir
    import shutil
    import shear_margin
    from tillsim.run import snapshot_paths
    cons = snapshot_paths("shear_margin_small-consolidate", str(d / "output"))
    if not cons:
        pytest.skip("needs the consolidated packing of test_shear_margin_small")
    w = tmp_path / "restored"
    (w / "output").mkdir(parents=True)
    shutil.copy(cons[-1], w / "output")
    shear_margin.main(["--small", "--backend", "cpu", "--threads", "1", "--quiet", "--tillsim", exe,
                       "--workdir", str(w), "--stage", "run", "--resume", "--t-shear", "0.05"])
    assert len(snapshot_paths("shear_margin_small-shear", str(w / "output"))) == 2  # t = 0 and 0.05 s
    assert not snapshot_paths("shear_margin_small-settle", str(w / "output"))


def test_shear_margin_resume(workdir):
    """--resume continues the shear stage from its newest snapshot (a run in chunks); wall times add up."""
    d, exe = workdir
    import shear_margin
    from tillsim.run import snapshot_paths
    import tillsim.format as tf
    out_dir = str(d / "output")
    if not snapshot_paths("shear_margin_small-shear", out_dir):
        pytest.skip("needs the shear stage of test_shear_margin_small")
    before = snapshot_paths("shear_margin_small-shear", out_dir)
    t_before = float(tf.read(before[-1])["time/t"])
    times = d / "output" / "figures" / "shear_margin_small-wall_time.json"
    w_before = json.load(open(times))
    shear_margin.main(["--small", "--backend", "cpu", "--threads", "1", "--quiet", "--tillsim", exe,
                       "--workdir", str(d), "--stage", "run", "--resume", "--t-shear", str(t_before + 0.1)])
    after = snapshot_paths("shear_margin_small-shear", out_dir)
    assert after[:len(before)] == before and len(after) == len(before) + 2  # file_dt 0.05 s
    last = tf.read(after[-1])
    t, dt = float(last["time/t"]), float(last["time/t"]) / int(last["time/step"])  # the run ends within a step
    assert t_before + 0.1 <= t < t_before + 0.1 + 1.01 * dt
    w = json.load(open(times))
    assert w["shear_chunks"] == w_before.get("shear_chunks", 1) + 1
    assert w["wall_time_shear_s"] > w_before["wall_time_shear_s"]


def test_shear_margin_until_critical(workdir, tmp_path):
    """--until-critical shears in chunks of critical_check s (exact restarts: the same grains as the
    one-piece run of test_shear_margin_small) and ends on the critical-state test or at t_shear."""
    d, exe = workdir
    import shutil
    import numpy as np
    import shear_margin
    import tillsim.format as tf
    from tillsim.run import snapshot_paths
    one_piece = snapshot_paths("shear_margin_small-shear", str(d / "output"))
    cons = snapshot_paths("shear_margin_small-consolidate", str(d / "output"))
    if not one_piece or not cons:
        pytest.skip("needs the run of test_shear_margin_small")
    w = tmp_path / "critical"
    (w / "output").mkdir(parents=True)
    shutil.copy(cons[-1], w / "output")
    shear_margin.main(["--small", "--backend", "cpu", "--threads", "1", "--quiet", "--tillsim", exe,
                       "--workdir", str(w), "--stage", "run", "--until-critical"])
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
    # the verdict is the test's on the snapshots left behind
    again = shear_margin.critical_state(c, [tf.read(p) for p in chunked if os.path.exists(p)])
    assert again["critical"] == verdict["critical"]


def test_critical_state_waits_for_a_full_window():
    import shear_margin
    c = shear_margin.config(True)
    snaps = [{"time/t": np.float64(0.05 * k)} for k in range(4)]  # 0.15 s < after + window
    assert shear_margin.critical_state(c, snaps) == {"t": 0.15000000000000002, "critical": False}


def test_pressure_gradient_small(workdir):
    d, exe = workdir  # reuses the consolidated packing of test_shear_margin_small when it ran first
    import pressure_gradient
    out = pressure_gradient.main(["--small", "--backend", "cpu", "--threads", "1", "--quiet", "--tillsim", exe,
                                  "--workdir", str(d), "--gradients", "0,30000", "--t-shear", "0.3"])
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
