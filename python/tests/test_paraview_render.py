"""view_run.py rendered by a real ParaView: every view of a small run with a fluid grid is written,
not blank and unlike the others; the colour ranges are those of the whole frame, finite, and the
same from the binary and the ASCII VTK files.

Needs ParaView's pvbatch (or pvpython): TILLSIM_PVBATCH=/opt/pv/bin/pvbatch (tools/paraview-private
sets one up beside a tillsim build), the tillsim program with VTK (TILLSIM_BIN, set by ctest) and,
without a display, Xvfb (Debian's ParaView renders through X; apt-get install xvfb). Skipped,
saying which is missing, otherwise.
"""
import itertools
import math
import os
import pathlib
import re
import select
import shutil
import subprocess

import numpy as np
import pytest

import tillsim.format as tf
from tillsim.builder import Simulation
from tillsim.paraview import camera as cam

VIEW_RUN = pathlib.Path(__file__).resolve().parents[1] / "tillsim" / "paraview" / "view_run.py"
SIZE = (400, 300)  # pixels
WROTE = re.compile(r"wrote (?P<png>\S+) \(t = (?P<t>\S+) s; speed (?P<v0>\S+) to (?P<v1>\S+) m/s"
                   r"(; p (?P<p0>\S+) to (?P<p1>\S+) Pa)?\)")


def _pvbatch():
    exe = os.environ.get("TILLSIM_PVBATCH")
    if not exe:
        pytest.skip("TILLSIM_PVBATCH is not set: name ParaView's pvbatch (tools/paraview-private makes one) "
                    "to render the ParaView views")
    if not shutil.which(exe):
        pytest.fail(f"TILLSIM_PVBATCH={exe} is not a program")
    return exe


@pytest.fixture(scope="module")
def display():
    """The X display to render on: $DISPLAY, else a private Xvfb: -displayfd says when it takes
    connections; -noreset keeps it from resetting when its last client disconnects (without it,
    about one pvbatch run in five aborted with "bad X server connection")."""
    if os.environ.get("DISPLAY"):
        yield os.environ["DISPLAY"]
        return
    xvfb = shutil.which("Xvfb")
    if not xvfb:
        pytest.skip("no display and no Xvfb (apt-get install xvfb): Debian's ParaView renders through X")
    r, w = os.pipe()
    server = subprocess.Popen([xvfb, "-displayfd", str(w), "-noreset", "-screen", "0", "1280x1024x24", "-nolisten", "tcp"],
                              pass_fds=(w,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(w)
    try:
        ready, _, _ = select.select([r], [], [], 30.0)
        number = os.read(r, 64).decode().strip() if ready else ""
        assert number.isdigit(), "Xvfb did not start within 30 s"
        yield ":" + number
    finally:
        os.close(r)
        server.terminate()
        server.wait(timeout=30)


def _tillsim(args, cwd):
    exe = os.environ.get("TILLSIM_BIN")
    if not exe or not os.path.exists(exe):
        pytest.skip("TILLSIM_BIN does not name the tillsim program (ctest sets it)")
    r = subprocess.run([exe] + args, cwd=cwd, capture_output=True, text=True, timeout=120)
    if r.returncode != 0 and "without VTK" in r.stderr:
        pytest.skip("this tillsim was built without VTK: " + r.stderr.strip())
    assert r.returncode == 0, r.stderr


@pytest.fixture(scope="module")
def rendered(tmp_path_factory, display):
    """A settling column with a fluid grid, written with --vtk (binary) and converted to ASCII;
    every view rendered from the binary files, the y view also without the clip and from ASCII."""
    pvbatch = _pvbatch()
    d = tmp_path_factory.mktemp("pvrender")
    sim = Simulation("column")
    sim.set_domain(length=(0.06, 0.06, 0.1), periodic=(True, True))
    sim.add_random_grains(80, radius_mean=0.005, seed=2, placement="grow")
    sim.set_material(E=2e6, mu=0.5, rho_s=2600.0)
    sim.set_fluid(grid=(3, 3, 5), eta=1e-3, beta_f=4.5e-8, k_c=3.5e-13)
    sim.set_time(t_end=0.004, file_dt=0.002)
    inp = sim.write(str(d / "input" / "column.bin"))
    _tillsim(["run", inp, "--backend", "cpu", "--threads", "1", "--output-dir", "out", "--vtk", "--quiet"], d)
    snaps = sorted((d / "out").glob("column.output*.bin"))
    _tillsim(["vtk", *map(str, snaps), "--output-dir", "ascii", "--vtk-ascii", "--quiet"], d)

    cases = {v: ("out", ["--view", v]) for v in cam.VIEWS}
    cases["y-no-clip"] = ("out", ["--view", "y", "--no-clip"])
    cases["y-ascii"] = ("ascii", ["--view", "y"])
    out = {}
    for name, (folder, args) in cases.items():
        png = d / f"{name}.png"
        cmd = [pvbatch, str(VIEW_RUN), str(d / folder / "column"), "--screenshot", str(png),
               "--size", *map(str, SIZE)] + args
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=180, env=dict(os.environ, DISPLAY=display))
        assert r.returncode == 0, f"{' '.join(cmd)}: exit {r.returncode}\n{r.stdout[-3000:]}{r.stderr[-3000:]}"
        m = WROTE.search(r.stdout)
        assert m, f"no 'wrote' line in the output of {' '.join(cmd)}:\n{r.stdout[-3000:]}"
        out[name] = (png, m)
    return tf.read(str(snaps[-1])), out


def _image(png):
    from matplotlib import image  # python3-matplotlib
    a = image.imread(str(png))
    return np.round(a[..., :3] * 255).astype(np.uint8)


def test_every_view_is_written_not_blank_and_unlike_the_others(rendered):
    pytest.importorskip("matplotlib", reason="reading the PNGs needs matplotlib (apt-get install python3-matplotlib)")
    _, out = rendered
    images = {}
    for name, (png, _) in out.items():
        a = _image(png)
        assert a.shape == (SIZE[1], SIZE[0], 3), name
        colours, counts = np.unique(a.reshape(-1, 3), axis=0, return_counts=True)
        background = counts.max() / counts.sum()
        assert background < 0.95 and len(colours) > 100, f"{name}: {len(colours)} colours, background {background:.3f}"
        images[name] = a
    for a, b in itertools.combinations([n for n in out if n != "y-ascii"], 2):
        differ = np.any(images[a] != images[b], axis=2).mean()
        assert differ > 0.01, f"the {a} and {b} images are alike ({differ:.4f} of the pixels differ)"


def test_the_speed_range_is_the_whole_frames_in_every_view(rendered):
    snap, out = rendered
    v = snap["grains/velocity"].astype(np.float32).astype(np.float64)  # the files hold Float32
    speed = np.sqrt((v * v).sum(axis=1))
    assert speed.max() > 0.01  # the grains fall: a range to show
    for name, (_, m) in out.items():
        assert float(m["t"]) == pytest.approx(float(snap["time/t"]), rel=1e-8), name
        lo, hi = float(m["v0"]), float(m["v1"])
        # not the range of the grains the clip left: the same colours mean the same speed in each view
        assert (lo, hi) == pytest.approx((speed.min(), speed.max()), rel=1e-6), name


def test_the_pressure_range_is_finite_and_the_slices(rendered):
    snap, out = rendered
    p = snap["fluid/pressure"]
    for name, (_, m) in out.items():
        assert m["p0"] is not None, f"{name}: no pressure slice"
        lo, hi = float(m["p0"]), float(m["p1"])
        assert math.isfinite(lo) and math.isfinite(hi) and lo < hi, name
        assert p.min() - 1e-6 <= lo and hi <= p.max() + 1e-6, name


def test_ascii_and_binary_files_give_the_same_picture(rendered):
    pytest.importorskip("matplotlib", reason="reading the PNGs needs matplotlib (apt-get install python3-matplotlib)")
    _, out = rendered
    a, b = out["y"], out["y-ascii"]
    assert [a[1][k] for k in ("v0", "v1", "p0", "p1")] == [b[1][k] for k in ("v0", "v1", "p0", "p1")]
    assert np.array_equal(_image(a[0]), _image(b[0]))


def _large_colours(a, share=0.005):
    """The saturated colours covering at least `share` of the image each (the slice's cells; the
    grains are shaded spheres, the walls and background grey)."""
    colours, counts = np.unique(a.reshape(-1, 3), axis=0, return_counts=True)
    keep = (counts >= share * counts.sum()) & (colours.max(axis=1).astype(int) - colours.min(axis=1) > 40)
    return {tuple(c) for c in colours[keep]}


def test_the_slice_has_the_scalar_bars_colours_from_any_side(rendered):
    pytest.importorskip("matplotlib", reason="reading the PNGs needs matplotlib (apt-get install python3-matplotlib)")
    _, out = rendered
    # iso and y show the same slice (normal y, through the packing's centre, the same range); seen
    # face-on (y) its cells have their colour-map colours, and unlit they keep them seen slantwise.
    iso, y = _image(out["iso"][0]), _image(out["y"][0])
    cells = _large_colours(iso)
    assert len(cells) >= 3, "no slice cells in the iso view"
    face_on = {tuple(c) for c in np.unique(y.reshape(-1, 3), axis=0)}
    assert cells <= face_on, f"slice colours of the iso view not in the y view (shaded?): {sorted(cells - face_on)}"
