"""Show a tillsim run in ParaView: grains as spheres scaled by `radius`, coloured by their speed,
the walls as translucent quads and, when the run has a fluid grid, a slice of the pore pressure
through the centre of the packing, facing the camera, with the grains in front of it clipped away.
Reads the .pvd series that `tillsim run --vtk` or `tillsim vtk` write.

    pvpython python/tillsim/paraview/view_run.py output/NAME                       # interactive window
    pvbatch  python/tillsim/paraview/view_run.py output/NAME --screenshot run.png  # a PNG
    (headless: xvfb-run -a -s -noreset pvbatch ...; docs/outputs.md)
    pvbatch  python/tillsim/paraview/view_run.py output/NAME.grains.pvd --frame 0 --screenshot first.png
    pvbatch  python/tillsim/paraview/view_run.py output/NAME --view x --screenshot across.png  # across y

--view: x (the y-z plane: across the shear margin), y (the x-z plane, the default), z (from
above) or iso; the geometry is tillsim/paraview/camera.py.

In the ParaView GUI: View > Python Shell > Run Script, with the environment variable TILLSIM_RUN
set to output/NAME (the script then only sets up the pipeline).
"""
import argparse
import math
import os
import sys
import xml.etree.ElementTree as ET

if not __package__:  # run as a script by pvpython: the tillsim package is two folders up
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
from tillsim.paraview import camera as cam  # noqa: E402

pv = None  # paraview.simple, imported by main (this module imports without ParaView, for its tests)

# Scalar bar titles: Debian's ParaView font has no '|' glyph (it draws "|v|" as "v").
SPEED_TITLE = "speed (m/s)"
PRESSURE_TITLE = "p (Pa)"


def fail(message):
    """Bad input: one line on stderr, exit status 2."""
    print(f"view_run.py: {message}", file=sys.stderr)
    raise SystemExit(2)


def _import_paraview():
    global pv
    try:
        from paraview import simple
    except ImportError:  # plain python: say how to run it
        sys.exit("view_run.py needs ParaView's Python: run it with pvpython or pvbatch "
                 "(tools/paraview-private sets one up beside a tillsim build)")
    pv = simple


def run_prefix(arg):
    """output/NAME from output/NAME, output/NAME.grains.pvd or output/NAME.outputNNNNN.bin."""
    for suffix in (".grains.pvd", ".walls.pvd", ".fluid.pvd"):
        if arg.endswith(suffix):
            return arg[: -len(suffix)]
    base, ext = os.path.splitext(arg)
    if ext == ".bin" and ".output" in base:
        return base[: base.rindex(".output")]
    return arg


def series_times(prefix):
    """The frame times (s) of PREFIX.grains.pvd, read before ParaView starts (bad input: exit 2)."""
    pvd = prefix + ".grains.pvd"
    fix = f"write it with `tillsim run ... --vtk` or `tillsim vtk {prefix}.output*.bin`"
    if not os.path.exists(pvd):
        fail(f"{pvd} not found: {fix}")
    try:
        times = [float(d.get("timestep", "0")) for d in ET.parse(pvd).getroot().iter("DataSet")]
    except (ET.ParseError, ValueError) as e:
        fail(f"{pvd} is not a .pvd series ({e}): {fix}")
    if not times:
        fail(f"{pvd} has no frames: {fix}")
    return times


def frame_time(times, frame, prefix):
    """The time of frame `frame` (negative: from the end) of the series."""
    if not -len(times) <= frame < len(times):
        fail(f"--frame {frame}: {prefix}.grains.pvd has {len(times)} frames (give 0 to {len(times) - 1}, "
             f"or -1 for the last)")
    return times[frame]


def setup(prefix, view, direction="y", slice_normal=None, clip=True, time=0.0):
    """Builds the pipeline in `view` for the camera `direction` (camera.VIEWS) at `time` (s);
    returns the grains reader and the pressure slice's display (None without a fluid grid)."""
    grains = pv.PVDReader(registrationName="grains", FileName=prefix + ".grains.pvd")
    grains.UpdatePipeline(time)
    fluid_pvd = prefix + ".fluid.pvd"
    fluid, plane = None, None
    if os.path.exists(fluid_pvd):
        fluid = pv.PVDReader(registrationName="fluid", FileName=fluid_pvd)
        fluid.UpdatePipeline(time)
        plane = cam.slice_plane(direction, fluid.GetDataInformation().GetBounds(), slice_normal,
                                grains=grains.GetDataInformation().GetBounds())
    shown = grains
    if plane and clip:  # the grains between the slice and the camera would hide it
        shown = pv.Clip(registrationName="grains behind the slice", Input=grains)
        shown.ClipType = "Plane"
        shown.ClipType.Origin = list(plane[0])
        shown.ClipType.Normal = list(plane[1])
        shown.Invert = 1       # keep (x - origin) . normal <= 0: the far side (camera.kept_by_clip)
        shown.Crinkleclip = 1  # whole grains, not cut vertices
    g = pv.Show(shown, view)
    g.SetRepresentationType("Point Gaussian")
    g.ShaderPreset = "Sphere"
    g.ScaleByArray = 1
    g.SetScaleArray = ["POINTS", "radius"]
    if hasattr(g, "UseScaleFunction"):
        g.UseScaleFunction = 0          # the radius array is the sphere radius, in m
    g.GaussianRadius = 1.0
    pv.ColorBy(g, ("POINTS", "velocity", "Magnitude"))
    g.SetScalarBarVisibility(view, True)
    lut = pv.GetColorTransferFunction("velocity")
    lut.ApplyPreset("Viridis (matplotlib)", True)
    lut.AutomaticRescaleRangeMode = "Never"  # main sets the range: that of every grain of the frame
    bar = pv.GetScalarBar(lut, view)
    bar.Title = SPEED_TITLE
    bar.ComponentTitle = ""

    walls_pvd = prefix + ".walls.pvd"
    if os.path.exists(walls_pvd):
        walls = pv.PVDReader(registrationName="walls", FileName=walls_pvd)
        w = pv.Show(walls, view)
        w.SetRepresentationType("Surface With Edges")
        pv.ColorBy(w, ("CELLS", None))
        w.DiffuseColor = [0.7, 0.7, 0.75]
        w.Opacity = 0.15

    s = None
    if fluid is not None:
        cut = pv.Slice(registrationName="pressure slice", Input=fluid)
        cut.SliceType = "Plane"
        cut.SliceType.Origin = list(plane[0])
        cut.SliceType.Normal = list(plane[1])
        s = pv.Show(cut, view)
        pv.ColorBy(s, ("CELLS", "pressure"))
        s.SetScalarBarVisibility(view, True)
        s.Opacity = 1.0 if clip else 0.8  # opaque in front of the clipped grains
        s.Ambient, s.Diffuse = 1.0, 0.0   # unlit: the slice's colours read against the bar from any side
        pv.GetScalarBar(pv.GetColorTransferFunction("pressure"), view).Title = PRESSURE_TITLE

    try:
        t = pv.AnnotateTimeFilter(registrationName="time", Input=grains)
        t.Format = "t = {time:.4f} s"
        td = pv.Show(t, view)
        td.FontSize = 14
        td.WindowLocation = "Upper Left Corner"
    except Exception:  # older ParaView: another format syntax; the time is optional
        pass
    return grains, s


def colour_ranges(grains, slice_display):
    """Sets the colour ranges at the time shown: the speed of every grain of the frame (not only of
    those the clip keeps, so that a colour is the same speed in every view) and the pressure on the
    slice. Returns ((speed min, max) m/s, (p min, max) Pa or None)."""
    speed = tuple(grains.PointData["velocity"].GetRange(-1))  # -1: the magnitude
    pv.GetColorTransferFunction("velocity").RescaleTransferFunction(*speed)
    pressure = None
    if slice_display is not None:
        slice_display.RescaleTransferFunctionToDataRange(False, True)
        points = pv.GetColorTransferFunction("pressure").RGBPoints  # x, r, g, b per control point
        pressure = (points[0], points[-4])
    for what, (lo, hi) in (("velocity", speed), ("pressure", pressure or (0.0, 0.0))):
        if not (math.isfinite(lo) and math.isfinite(hi)):  # tillsim writes none: another program's files
            fail(f"the {what} array holds an infinity ({lo} to {hi}): VTK files for this view hold "
                 "finite values or NaN; rewrite them with `tillsim vtk`")
    return speed, pressure


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", nargs="?", default=os.environ.get("TILLSIM_RUN"),
                    help="output/NAME (or NAME.grains.pvd, or a snapshot of the run)")
    ap.add_argument("--screenshot", help="render headless into this PNG and exit")
    ap.add_argument("--frame", type=int, default=-1, help="frame to show (default: the last)")
    ap.add_argument("--size", type=int, nargs=2, default=(1600, 1000), metavar=("W", "H"))
    ap.add_argument("--view", choices=cam.VIEWS, default="y",
                    help="camera direction: x (across the shear margin, y-z plane), y (x-z plane), z (from "
                         "above), iso (default: y)")
    ap.add_argument("--slice-normal", type=float, nargs=3, default=None,
                    help="normal of the pressure slice (default: facing the camera)")
    ap.add_argument("--no-clip", action="store_true", help="keep the grains in front of the pressure slice")
    a = ap.parse_args(argv)
    if not a.run:
        ap.error("give the run (output/NAME) or set TILLSIM_RUN")
    if a.slice_normal is not None:
        try:
            cam.slice_plane(a.view, (0.0, 1.0, 0.0, 1.0, 0.0, 1.0), a.slice_normal)
        except ValueError as e:
            ap.error(f"--slice-normal: {e}")
    return a


def main(argv=None):
    a = parse_args(argv)
    prefix = run_prefix(a.run)
    t = frame_time(series_times(prefix), a.frame, prefix)  # bad input is refused before ParaView starts
    _import_paraview()

    try:
        pv.LoadPalette("WhiteBackground")  # dark text and axes on white
    except Exception:
        pass
    view = pv.GetActiveViewOrCreate("RenderView")
    view.ViewSize = list(a.size)
    view.OrientationAxesVisibility = 1
    grains, slice_display = setup(prefix, view, a.view, a.slice_normal, clip=not a.no_clip, time=t)

    scene = pv.GetAnimationScene()
    scene.UpdateAnimationUsingDataTimeSteps()
    scene.AnimationTime = t
    grains.UpdatePipeline(t)
    speed, pressure = colour_ranges(grains, slice_display)
    pv.Render(view)  # the first render resets the camera: set it afterwards
    position, focal, up = cam.camera(a.view, grains.GetDataInformation().GetBounds())
    view.CameraPosition = list(position)
    view.CameraFocalPoint = list(focal)
    view.CameraViewUp = list(up)
    view.ResetCamera()
    pv.Render(view)
    if a.screenshot:
        pv.SaveScreenshot(a.screenshot, view, ImageResolution=list(a.size))
        ranges = f"speed {speed[0]:.9g} to {speed[1]:.9g} m/s"
        if pressure:
            ranges += f"; p {pressure[0]:.9g} to {pressure[1]:.9g} Pa"
        print(f"view_run.py: wrote {a.screenshot} (t = {t:.9g} s; {ranges})")
    elif hasattr(pv, "Interact"):
        pv.Interact(view)


if __name__ == "__main__":
    main()
