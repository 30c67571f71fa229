"""The camera and pressure-slice geometry of view_run.py, in plain Python (no ParaView), so that it
can be tested anywhere.

Views (the direction the camera looks from, towards the centre of the data):

    x    from +x along -x: the y-z plane, the structure across the shear margin (y) with depth
    y    from -y along +y: the x-z plane, shear direction (x) with depth
    z    from +z down: the x-y plane, map view
    iso  from (+x, -y, +z): the three faces of the box

The pore-pressure slice is the plane through the centre of the packing facing the camera (for
iso: the x-z plane, normal y); the grains between it and the camera are clipped away, so the slice
is drawn in front of the grains that remain rather than hidden behind them.
"""
import math

VIEWS = ("x", "y", "z", "iso")

# Unit vector from the focal point towards the camera, and the view-up vector, per view.
_TOWARDS_CAMERA = {"x": (1.0, 0.0, 0.0), "y": (0.0, -1.0, 0.0), "z": (0.0, 0.0, 1.0),
                   "iso": (1 / math.sqrt(3), -1 / math.sqrt(3), 1 / math.sqrt(3))}
_UP = {"x": (0.0, 0.0, 1.0), "y": (0.0, 0.0, 1.0), "z": (0.0, 1.0, 0.0), "iso": (0.0, 0.0, 1.0)}
# The slice normal (pointing towards the camera's side) per view.
_SLICE_NORMAL = {"x": (1.0, 0.0, 0.0), "y": (0.0, -1.0, 0.0), "z": (0.0, 0.0, 1.0), "iso": (0.0, -1.0, 0.0)}


def _check(view):
    if view not in VIEWS:
        raise ValueError(f"view must be one of {', '.join(VIEWS)}, not {view!r}")


def centre(bounds):
    """Centre of (xmin, xmax, ymin, ymax, zmin, zmax)."""
    return tuple(0.5 * (bounds[2 * k] + bounds[2 * k + 1]) for k in range(3))


def camera(view, bounds):
    """(position, focal_point, view_up) for `view` of the box `bounds` (m): the camera two box
    diagonals away from the centre, looking at it (ParaView's ResetCamera then fits the zoom)."""
    _check(view)
    c = centre(bounds)
    diag = math.sqrt(sum((bounds[2 * k + 1] - bounds[2 * k]) ** 2 for k in range(3))) or 1.0
    d = _TOWARDS_CAMERA[view]
    position = tuple(c[k] + 2.0 * diag * d[k] for k in range(3))
    return position, c, _UP[view]


def slice_plane(view, bounds, normal=None, grains=None):
    """(origin, normal) of the pressure slice, facing the camera of `view` (or the given normal):
    through the centre of the `grains` bounds (clamped into the fluid grid `bounds`), else of the
    grid. The grid spans the whole domain, often far above a settled packing: a slice through
    its centre would miss the grains (view z) or cut them off-centre."""
    _check(view)
    n = tuple(float(v) for v in (normal if normal is not None else _SLICE_NORMAL[view]))
    length = math.sqrt(sum(v * v for v in n))
    if not length > 0:
        raise ValueError(f"slice normal must be a non-zero vector, not {normal!r}")
    n = tuple(v / length for v in n)
    if sum(n[k] * _TOWARDS_CAMERA[view][k] for k in range(3)) < 0:
        n = tuple(-v for v in n)  # towards the camera, so the clip below keeps the far side
    if grains is None:
        return centre(bounds), n
    c = centre(grains)
    return tuple(min(max(c[k], bounds[2 * k]), bounds[2 * k + 1]) for k in range(3)), n


def kept_by_clip(point, origin, normal):
    """Whether the grain clip keeps a grain at `point`: it lies on the far side of the slice plane
    from the camera, (point - origin) . normal <= 0 (ParaView's Clip with Invert on keeps it)."""
    return sum((point[k] - origin[k]) * normal[k] for k in range(3)) <= 0
