"""The camera, slice and clip geometry of the ParaView view (tillsim.paraview.camera), and
view_run.py's options, without ParaView."""
import math

import pytest

from tillsim.paraview import camera as cam
from tillsim.paraview import view_run

BOX = (0.0, 0.16, -0.1, 0.3, 0.0, 0.9)  # xmin, xmax, ymin, ymax, zmin, zmax (m)


def _dot(a, b):
    return sum(x * y for x, y in zip(a, b))


@pytest.mark.parametrize("view, axis, sign", [("x", 0, 1), ("y", 1, -1), ("z", 2, 1)])
def test_axis_views_look_along_their_axis_at_the_centre(view, axis, sign):
    pos, focal, up = cam.camera(view, BOX)
    assert focal == pytest.approx((0.08, 0.1, 0.45))
    d = [p - f for p, f in zip(pos, focal)]
    assert sign * d[axis] > 0 and all(abs(d[k]) < 1e-12 for k in range(3) if k != axis)
    assert _dot(d, up) == pytest.approx(0.0)  # up is across the line of sight
    assert math.dist(pos, focal) > math.dist(BOX[0::2], BOX[1::2])  # outside the box


def test_x_view_shows_y_across_the_screen_and_depth_up():
    pos, focal, up = cam.camera("x", BOX)
    assert up == (0.0, 0.0, 1.0)
    right = (0.0, 1.0, 0.0)  # the screen's horizontal: perpendicular to the sight line and up
    assert _dot(right, [p - f for p, f in zip(pos, focal)]) == 0 and _dot(right, up) == 0


def test_iso_view_sees_three_faces():
    pos, focal, up = cam.camera("iso", BOX)
    d = [p - f for p, f in zip(pos, focal)]
    assert d[0] > 0 and d[1] < 0 and d[2] > 0 and up == (0.0, 0.0, 1.0)


@pytest.mark.parametrize("view", cam.VIEWS)
def test_the_slice_faces_the_camera_and_the_clip_removes_the_grains_in_front(view):
    pos, focal, _ = cam.camera(view, BOX)
    origin, n = cam.slice_plane(view, BOX)
    assert origin == pytest.approx(focal)
    assert _dot(n, [p - f for p, f in zip(pos, focal)]) > 0
    between = [f + 0.1 * (p - f) for p, f in zip(pos, focal)]  # a grain between slice and camera
    behind = [f - 0.1 * (p - f) for p, f in zip(pos, focal)]
    assert not cam.kept_by_clip(between, origin, n)
    assert cam.kept_by_clip(behind, origin, n)


def test_a_given_slice_normal_is_turned_towards_the_camera():
    _, n = cam.slice_plane("y", BOX, normal=(0, 2, 0))
    assert n == pytest.approx((0.0, -1.0, 0.0))
    with pytest.raises(ValueError, match="slice normal"):
        cam.slice_plane("y", BOX, normal=(0, 0, 0))
    with pytest.raises(ValueError, match="view must be one of x, y, z, iso"):
        cam.camera("top", BOX)


def test_view_run_options():
    a = view_run.parse_args(["output/run", "--view", "x"])
    assert a.view == "x" and a.slice_normal is None and a.no_clip is False
    assert view_run.parse_args(["output/run"]).view == "y"
    with pytest.raises(SystemExit):
        view_run.parse_args(["output/run", "--view", "top"])
    assert view_run.run_prefix("output/r.grains.pvd") == "output/r"


def test_the_slice_goes_through_the_grains_not_the_empty_grid_above_them():
    grid = (0.0, 0.1, 0.0, 0.1, 0.0, 0.6)       # a tall fluid grid over a settled packing
    packing = (0.01, 0.09, 0.01, 0.09, 0.0, 0.12)
    origin, n = cam.slice_plane("z", grid, grains=packing)
    assert origin == pytest.approx((0.05, 0.05, 0.06)) and n == pytest.approx((0.0, 0.0, 1.0))
    origin, _ = cam.slice_plane("x", grid, grains=(0.2, 0.3, -0.5, -0.4, 0.0, 0.1))  # a grain outside
    assert origin == pytest.approx((0.1, 0.0, 0.05))  # clamped into the grid


def _pvd(path, times):
    entries = "".join(f'<DataSet timestep="{t!r}" file="f{i}.vtu"/>' for i, t in enumerate(times))
    path.write_text(f'<VTKFile type="Collection"><Collection>{entries}</Collection></VTKFile>')


def test_frames_are_read_from_the_series_and_a_missing_frame_is_refused(tmp_path, capsys):
    _pvd(tmp_path / "r.grains.pvd", [0.0, 0.05, 0.1])
    times = view_run.series_times(str(tmp_path / "r"))
    assert times == [0.0, 0.05, 0.1]
    assert view_run.frame_time(times, -1, str(tmp_path / "r")) == 0.1
    assert view_run.frame_time(times, 1, str(tmp_path / "r")) == 0.05
    with pytest.raises(SystemExit) as e:
        view_run.frame_time(times, 3, str(tmp_path / "r"))
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--frame 3" in err and "3 frames" in err and "r.grains.pvd" in err


@pytest.mark.parametrize("content, why", [(None, "not found"), ("<VTKFile", "not a .pvd series"),
                                          ('<VTKFile type="Collection"><Collection/></VTKFile>', "no frames")])
def test_a_missing_or_broken_series_is_one_line_and_exit_2(tmp_path, capsys, content, why):
    if content is not None:
        (tmp_path / "r.grains.pvd").write_text(content)
    with pytest.raises(SystemExit) as e:
        view_run.series_times(str(tmp_path / "r"))
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2 and "\n" not in err and why in err and "r.grains.pvd" in err and "tillsim" in err


def test_scalar_bar_titles_use_glyphs_every_paraview_font_has():
    # Debian's ParaView draws "|v|" as "v": its font has no '|'.
    for title in (view_run.SPEED_TITLE, view_run.PRESSURE_TITLE):
        assert set(title) <= set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789 ()/^-")


def test_a_zero_slice_normal_is_refused_before_paraview_starts(capsys):
    with pytest.raises(SystemExit) as e:
        view_run.parse_args(["output/run", "--slice-normal", "0", "0", "0"])
    assert e.value.code == 2 and "--slice-normal" in capsys.readouterr().err
