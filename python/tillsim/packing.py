"""Random dense packings by radius growth with overlap relaxation (numpy only).

Grains start at uniformly random centres with their radii scaled down to a volume fraction of
0.2; the scale grows to 1 in steps, and after each step overlapping pairs are pushed apart
(each by half the overlap, under-relaxed) and grains are kept clear of the non-periodic faces,
until no pair overlaps.  Below the jamming fraction (about 0.64 for equal spheres, less against
flat walls) a state without overlap exists and the relaxation finds it; the result is random and
isotropic, unlike a lattice.  Pairs are found on a cell grid (cells at least one interaction
range wide) and kept in a Verlet list with a skin, rebuilt when a grain has moved by half of it.
"""

import math

import numpy as np

START_FRACTION = 0.2   # volume fraction of the scaled-down radii at the start
GROWTH_STEPS = 12      # scale steps from there to the full radii
INFLATE = 1e-2         # relative: the relaxation works on radii this much larger ...
FINAL_TOLERANCE = 9e-3  # ... and ends when no pair overlaps by more than this of r_i + r_j: no true overlap
STEP_TOLERANCE = 3e-2  # the tolerance of the growth steps before the last
RELAX = 0.8            # under-relaxation of the pair pushes (sums over several contacts overshoot)
MOMENTUM = 0.8         # fraction of the last displacement carried into the next sweep
SKIN = 0.3             # Verlet skin, in units of the largest radius
MAX_SWEEPS = 4000      # relaxation sweeps per growth step before giving up ...
STALL_SWEEPS = 300     # ... or once the worst overlap has not dropped by 1 % over this many sweeps
MAX_FRACTION = 0.7     # beyond random close packing of any narrow size distribution: not tried


def _cells(x, lo, length, per, size):
    """Cell grid of cells at least `size` wide: (number of cells per axis, cell index [n, 3])."""
    nc = np.maximum(1, np.floor(length / size).astype(int))
    c = np.floor((x - lo) / (length / nc)).astype(int)
    return nc, np.clip(c, 0, nc - 1)


def _pairs(x, lo, length, per, cutoff):
    """All pairs (i < j) closer than cutoff (minimum image on periodic axes)."""
    n = len(x)
    nc, c = _cells(x, lo, length, per, cutoff)
    cid = (c[:, 0] * nc[1] + c[:, 1]) * nc[2] + c[:, 2]
    order = np.argsort(cid, kind="stable")
    counts = np.bincount(cid, minlength=int(np.prod(nc)))
    k_max = int(counts.max())
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    table = np.full((len(counts), k_max), -1, dtype=np.int64)
    slot = np.arange(n) - start[cid[order]]
    table[cid[order], slot] = order
    ii, jj = [], []
    for d in np.stack(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1], indexing="ij"), -1).reshape(-1, 3):
        q = c + d
        ok = np.ones(n, dtype=bool)
        for a in range(3):
            if per[a]:
                q[:, a] %= nc[a]
            else:
                ok &= (q[:, a] >= 0) & (q[:, a] < nc[a])
        i = np.nonzero(ok)[0]
        qid = (q[i, 0] * nc[1] + q[i, 1]) * nc[2] + q[i, 2]
        cand = table[qid]
        i = np.repeat(i, k_max)
        j = cand.reshape(-1)
        keep = j > i
        ii.append(i[keep])
        jj.append(j[keep])
    i, j = np.concatenate(ii), np.concatenate(jj)
    if any(per[a] and nc[a] < 3 for a in range(3)):
        key = np.unique(i * n + j)  # a periodic axis of fewer than 3 cells visits a cell twice
        i, j = key // n, key % n
    dx = _separation(x, i, j, length, per)
    near = np.einsum("ij,ij->i", dx, dx) < cutoff * cutoff
    return i[near], j[near]


def _separation(x, i, j, length, per):
    d = x[j] - x[i]
    for a in range(3):
        if per[a]:
            d[:, a] -= length[a] * np.round(d[:, a] / length[a])
    return d


def grow_packing(r, lo, hi, per, rng, fixed_x=None, fixed_r=None):
    """Centres [n, 3] for grains of radii r in the box [lo, hi] (periodic axes per[a]) without
    overlap with each other or with the fixed grains (fixed_x, fixed_r), or None when the
    relaxation does not reach a state without overlap (too dense)."""
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    per = np.asarray(per, dtype=bool)
    length = hi - lo
    n = len(r)
    fx = np.zeros((0, 3)) if fixed_x is None else np.asarray(fixed_x, dtype=float)
    fr = np.zeros(0) if fixed_r is None else np.asarray(fixed_r, dtype=float)
    # Only the fixed grains within reach of the box matter.
    reach = (fx[:, 2] + fr > lo[2] - 2 * r.max()) & (fx[:, 2] - fr < hi[2] + 2 * r.max())
    fx, fr = fx[reach], fr[reach]
    a_lo = np.where(per, lo, lo[None, :] + r[:, None])   # allowed centres, per grain
    a_hi = np.where(per, hi, hi[None, :] - r[:, None])
    x = a_lo + (a_hi - a_lo) * rng.random((n, 3))
    rad = np.concatenate([r, fr])
    free = np.concatenate([np.ones(n, dtype=bool), np.zeros(len(fr), dtype=bool)])
    fraction = float(np.sum(r ** 3) * 4.0 / 3.0 * math.pi / np.prod(length))
    if fraction > MAX_FRACTION:
        return None
    s0 = min(1.0, (START_FRACTION / fraction) ** (1.0 / 3.0)) if fraction > 0 else 1.0
    skin = SKIN * float(rad.max())
    scales = np.linspace(s0, 1.0, GROWTH_STEPS if s0 < 1 else 1)
    for k, s in enumerate(scales):
        tol = FINAL_TOLERANCE if k == len(scales) - 1 else STEP_TOLERANCE
        x = _relax(x, fx, rad * s * (1.0 + INFLATE), free, lo, length, per, a_lo, a_hi, skin, tol)
        if x is None:
            return None
    return x


def _relax(x, fx, rad, free, lo, length, per, a_lo, a_hi, skin, tol):
    """Push overlapping pairs apart until none overlaps by more than tol (r_i + r_j); None after
    MAX_SWEEPS sweeps."""
    n = len(x)
    allx = np.concatenate([x, fx])
    ref = allx.copy()
    i = j = None
    share = np.where(free, 1.0, 0.0)
    vel = np.zeros_like(allx)  # heavy-ball momentum: the last displacement, carried on
    last_worst = best = math.inf
    best_at = 0
    for sweep in range(MAX_SWEEPS):
        if i is None:
            i, j = _pairs(allx, lo, length, per, 2.0 * float(rad.max()) + skin)
            ref = allx.copy()
            # Each grain of a pair moves by its share of the overlap: half, or all of it against a fixed grain.
            wi = np.where(free[j], 0.5, 1.0) * share[i]
            wj = np.where(free[i], 0.5, 1.0) * share[j]
        d = _separation(allx, i, j, length, per)
        dist = np.sqrt(np.einsum("ij,ij->i", d, d))
        contact = rad[i] + rad[j]
        over = contact - dist
        if not len(over) or np.max(over / contact) <= tol:
            return allx[:n]
        hit = over > 0
        push = over[hit] * RELAX / np.maximum(dist[hit], 1e-300)
        step = d[hit] * push[:, None]
        move = np.zeros_like(allx)
        for a in range(3):
            move[:, a] = np.bincount(j[hit], step[:, a] * wj[hit], len(allx)) \
                - np.bincount(i[hit], step[:, a] * wi[hit], len(allx))
        worst = float(np.max(over / contact))
        if worst < 0.99 * best:
            best, best_at = worst, sweep
        elif sweep - best_at > STALL_SWEEPS:
            return None
        if worst > last_worst:
            vel[:] = 0.0  # the push overshot: restart the momentum
        last_worst = worst
        vel = MOMENTUM * vel + move
        allx = allx + vel
        xs = allx[:n]
        for a in range(3):
            if per[a]:
                xs[:, a] = lo[a] + np.mod(xs[:, a] - lo[a], length[a])
                xs[:, a] = np.where(xs[:, a] >= lo[a] + length[a], lo[a], xs[:, a])
            else:
                xs[:, a] = np.clip(xs[:, a], a_lo[:, a], a_hi[:, a])
        dr = allx - ref
        for a in range(3):
            if per[a]:
                dr[:, a] -= length[a] * np.round(dr[:, a] / length[a])
        if np.max(np.einsum("ij,ij->i", dr, dr)) > (0.5 * skin) ** 2:
            i = None  # a grain moved by half the skin: find the pairs again
    return None
