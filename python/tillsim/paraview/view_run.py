"""Show a tillsim run in ParaView: grains as spheres scaled by `radius`, coloured by the velocity
magnitude, the walls as translucent quads and, when the run has a fluid grid, a slice of the pore
pressure.  Reads the .pvd series that `tillsim run --vtk` or `tillsim vtk` write.

    pvpython python/tillsim/paraview/view_run.py output/NAME                       # interactive window
    pvbatch  python/tillsim/paraview/view_run.py output/NAME --screenshot run.png  # headless PNG
    pvbatch  python/tillsim/paraview/view_run.py output/NAME.grains.pvd --frame 0 --screenshot first.png

In the ParaView GUI: View > Python Shell > Run Script, with the environment variable TILLSIM_RUN
set to output/NAME (the script then only sets up the pipeline).
"""
import argparse
import os
import sys

try:
    from paraview import simple as pv
except ImportError:  # plain python: say how to run it
    sys.exit("view_run.py needs ParaView's Python: run it with pvpython or pvbatch "
             "(Debian: apt-get install paraview)")


def run_prefix(arg):
    """output/NAME from output/NAME, output/NAME.grains.pvd or output/NAME.outputNNNNN.bin."""
    for suffix in (".grains.pvd", ".walls.pvd", ".fluid.pvd"):
        if arg.endswith(suffix):
            return arg[: -len(suffix)]
    base, ext = os.path.splitext(arg)
    if ext == ".bin" and ".output" in base:
        return base[: base.rindex(".output")]
    return arg


def setup(prefix, view, slice_normal=(0.0, 1.0, 0.0)):
    """Builds the pipeline in `view`; returns the grains reader (its TimestepValues are the times)
    and the coloured displays (rescale them once the time is set)."""
    grains_pvd = prefix + ".grains.pvd"
    if not os.path.exists(grains_pvd):
        raise SystemExit(f"{grains_pvd} not found: write it with `tillsim run ... --vtk` or "
                         f"`tillsim vtk {prefix}.output*.bin`")
    grains = pv.PVDReader(registrationName="grains", FileName=grains_pvd)
    g = pv.Show(grains, view)
    g.SetRepresentationType("Point Gaussian")
    g.ShaderPreset = "Sphere"
    g.ScaleByArray = 1
    g.SetScaleArray = ["POINTS", "radius"]
    if hasattr(g, "UseScaleFunction"):
        g.UseScaleFunction = 0          # the radius array is the sphere radius, in m
    g.GaussianRadius = 1.0
    pv.ColorBy(g, ("POINTS", "velocity", "Magnitude"))
    g.RescaleTransferFunctionToDataRange(True, False)
    g.SetScalarBarVisibility(view, True)
    lut = pv.GetColorTransferFunction("velocity")
    lut.ApplyPreset("Viridis (matplotlib)", True)
    bar = pv.GetScalarBar(lut, view)
    bar.Title = "|v| (m/s)"
    bar.ComponentTitle = ""
    coloured = [g]

    walls_pvd = prefix + ".walls.pvd"
    if os.path.exists(walls_pvd):
        walls = pv.PVDReader(registrationName="walls", FileName=walls_pvd)
        w = pv.Show(walls, view)
        w.SetRepresentationType("Surface With Edges")
        pv.ColorBy(w, ("CELLS", None))
        w.DiffuseColor = [0.7, 0.7, 0.75]
        w.Opacity = 0.15

    fluid_pvd = prefix + ".fluid.pvd"
    if os.path.exists(fluid_pvd):
        fluid = pv.PVDReader(registrationName="fluid", FileName=fluid_pvd)
        fluid.UpdatePipeline()
        b = fluid.GetDataInformation().GetBounds()
        cut = pv.Slice(registrationName="pressure slice", Input=fluid)
        cut.SliceType = "Plane"
        cut.SliceType.Origin = [(b[0] + b[1]) / 2, (b[2] + b[3]) / 2, (b[4] + b[5]) / 2]
        cut.SliceType.Normal = list(slice_normal)
        s = pv.Show(cut, view)
        pv.ColorBy(s, ("CELLS", "pressure"))
        s.RescaleTransferFunctionToDataRange(True, False)
        s.SetScalarBarVisibility(view, True)
        s.Opacity = 0.8
        pv.GetScalarBar(pv.GetColorTransferFunction("pressure"), view).Title = "p (Pa)"
        coloured.append(s)

    try:
        t = pv.AnnotateTimeFilter(registrationName="time", Input=grains)
        t.Format = "t = {time:.4f} s"
        td = pv.Show(t, view)
        td.FontSize = 14
        td.WindowLocation = "Upper Left Corner"
    except Exception:  # older ParaView: another format syntax; the time is optional
        pass
    return grains, coloured


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", nargs="?", default=os.environ.get("TILLSIM_RUN"),
                    help="output/NAME (or NAME.grains.pvd, or a snapshot of the run)")
    ap.add_argument("--screenshot", help="render headless into this PNG and exit")
    ap.add_argument("--frame", type=int, default=-1, help="frame to show (default: the last)")
    ap.add_argument("--size", type=int, nargs=2, default=(1600, 1000), metavar=("W", "H"))
    ap.add_argument("--slice-normal", type=float, nargs=3, default=(0.0, 1.0, 0.0))
    a = ap.parse_args(argv)
    if not a.run:
        ap.error("give the run (output/NAME) or set TILLSIM_RUN")

    try:
        pv.LoadPalette("WhiteBackground")  # dark text and axes on white
    except Exception:
        pass
    view = pv.GetActiveViewOrCreate("RenderView")
    view.ViewSize = list(a.size)
    view.OrientationAxesVisibility = 1
    grains, coloured = setup(run_prefix(a.run), view, a.slice_normal)

    times = list(grains.TimestepValues) if grains.TimestepValues else [0.0]
    scene = pv.GetAnimationScene()
    scene.UpdateAnimationUsingDataTimeSteps()
    scene.AnimationTime = times[a.frame]
    for d in coloured:
        d.RescaleTransferFunctionToDataRange(False, True)  # the range of the frame shown
    pv.Render(view)  # the first render resets the camera: set it afterwards
    view.CameraPosition = [0, -1, 0]   # look along +y at the x-z plane (shear, depth)
    view.CameraFocalPoint = [0, 0, 0]
    view.CameraViewUp = [0, 0, 1]
    view.ResetCamera()
    pv.Render(view)
    if a.screenshot:
        pv.SaveScreenshot(a.screenshot, view, ImageResolution=list(a.size))
        print(f"view_run.py: wrote {a.screenshot} (t = {times[a.frame]:.6g} s)")
    elif hasattr(pv, "Interact"):
        pv.Interact(view)


if __name__ == "__main__":
    main()
