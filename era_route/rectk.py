"""Numba kernels that rasterise many axis-aligned rectangles at once (not user API).

`raster.rasterise` and `pins.pin_reservation` hand every rectangle of one rule group (one
layer, one clearance, one set of via-metal sites) to these kernels in one call. Each
rectangle is an *item*: its corners in the coordinates of its *frame* (node (r, c) of the
frame sits at (fx + c * pitch, fy + r * pitch)), the grid index of the frame's node (0, 0),
and the box of grid nodes it may touch. The arithmetic is the closed form of `raster.py`'s
rectangle fast path (`_nodes_near_rect`, `_moves_near_rect`, `_rects_near_rect`), operation
for operation, so the results are the same bits; a test `hypot(a, b) < t` is decided from
the squares where they are clearly apart and by `hypot` itself otherwise (`_lt`), and a
move whose end nodes (or bounding box) are clearly far skips the distances that cannot
come close. Only the 45-degree octagon test is left to the caller (GEOS, as in
`raster._octagon_ends`): the kernels list its candidates.

Imports numpy and numba only.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

NUMBA_OPTS = dict(cache=True, nogil=True)
TOL = 1e-6  # = raster.TOL (numba freezes globals, so the value is a literal here)
# grid.DIRS[0:4] (dr, dc), as literals for the same reason
_DR4 = np.array([0, 1, 1, 1], dtype=np.int64)
_DC4 = np.array([1, 1, 0, -1], dtype=np.int64)


@njit(**NUMBA_OPTS)
def _gap(lo, hi, b0, b1):
    """raster._gap on scalars."""
    return max(max(b0 - hi, lo - b1), 0.0)


@njit(**NUMBA_OPTS)
def _lt(a, b, thr):
    """np.hypot(a, b) < thr, exactly, calling hypot only where a * a + b * b is too close
    to thr * thr to tell (hypot is within an ulp or so of the true value, the squares
    within a few: far inside the 1e-9 margin)."""
    if not thr > 0.0:
        return False
    q = a * a + b * b
    t2 = thr * thr
    if q < t2 * (1.0 - 1e-9):
        return True
    if q > t2 * (1.0 + 1e-9):
        return False
    return np.hypot(a, b) < thr


@njit(**NUMBA_OPTS)
def _pt_seg_lt(px, py, ax, ay, bx, by, thr):
    """raster._pt_seg(...) < thr."""
    vx = bx - ax
    vy = by - ay
    t = ((px - ax) * vx + (py - ay) * vy) / (vx * vx + vy * vy)
    t = min(max(t, 0.0), 1.0)
    return _lt(ax + t * vx - px, ay + t * vy - py, thr)


@njit(**NUMBA_OPTS)
def _diag_lt(ax, ay, bx, by, x0, y0, x1, y1, thr):
    """raster._seg_box_dist(...) < thr for one segment with dx, dy != 0 (a 45-degree move):
    the distance is the min of the terms below (0 if the segment meets the box), so it is
    below thr iff one of them is."""
    if not thr > 0.0:
        return False
    far = thr * (1.0 + 1e-9) + 1e-9  # the bounding boxes alone keep them apart: no term comes close
    if _gap(min(ax, bx), max(ax, bx), x0, x1) > far or _gap(min(ay, by), max(ay, by), y0, y1) > far:
        return False
    # Liang-Barsky: does the closed segment meet the closed box?
    t0 = 0.0
    t1 = 1.0
    dd = bx - ax
    ta = (x0 - ax) / dd
    tb = (x1 - ax) / dd
    t0 = max(t0, min(ta, tb))
    t1 = min(t1, max(ta, tb))
    dd = by - ay
    ta = (y0 - ay) / dd
    tb = (y1 - ay) / dd
    t0 = max(t0, min(ta, tb))
    t1 = min(t1, max(ta, tb))
    if t0 <= t1:
        return True
    return (_lt(_gap(ax, ax, x0, x1), _gap(ay, ay, y0, y1), thr)
            or _lt(_gap(bx, bx, x0, x1), _gap(by, by, y0, y1), thr)
            or _pt_seg_lt(x0, y0, ax, ay, bx, by, thr) or _pt_seg_lt(x1, y0, ax, ay, bx, by, thr)
            or _pt_seg_lt(x1, y1, ax, ay, bx, by, thr) or _pt_seg_lt(x0, y1, ax, ay, bx, by, thr))


@njit(**NUMBA_OPTS)
def _window(x0, y0, x1, y1, fx, fy, p, margin, lo_r, hi_r, lo_c, hi_c):
    """raster._window in frame coordinates, clipped to frame rows [lo_r, hi_r), cols [lo_c, hi_c)."""
    c0 = int(math.floor((x0 - margin - fx) / p)) - 1
    c1 = int(math.ceil((x1 + margin - fx) / p)) + 2
    r0 = int(math.floor((y0 - margin - fy) / p)) - 1
    r1 = int(math.ceil((y1 + margin - fy) / p)) + 2
    r0 = max(r0, lo_r)
    r1 = min(r1, hi_r)
    c0 = max(c0, lo_c)
    c1 = min(c1, hi_c)
    return r0, max(r1, r0), c0, max(c1, c0)


@njit(**NUMBA_OPTS)
def _grow(a, n):
    if n < a.shape[0]:
        return a
    b = np.empty((2 * a.shape[0] + 16, a.shape[1]), dtype=a.dtype)
    b[:n] = a[:n]
    return b


@njit(**NUMBA_OPTS)
def _rects(rects, frame, base, clip, lay, pitch, clr, half, reach, sites, site_clr, site_pair,
           dense, blocked, forbidden, via_bad, out_nodes, out_moves, out_sites):
    """Rasterise items i: rects[i] = (x0, y0, x1, y1) in the frame with origin frame[i];
    base[i] = grid (row, col) of frame node (0, 0); clip[i] = grid rows/cols (r0, r1, c0, c1)
    the item may touch; lay[i] its layer. Rules: nodes and planar moves at < clr - TOL,
    45-degree moves also by their end octagons of flats `half`, and per site m the via sites
    whose rectangle sites[m] (relative to the node) is at < site_clr[m] - TOL (via pair
    site_pair[m]). `reach`: how close to the rectangle an end node must be for its octagon
    to be a candidate (raster._octagon_ends).

    With `dense`, sets blocked[l, r, c], forbidden[l, r, c] bits (both directions of a move)
    and via_bad[pair, r, c]; otherwise appends (item, l, r, c) to out_nodes, (item, l, r, c, k)
    (one direction, 0 <= k < 4) to out_moves and (item, pair, r, c) to out_sites. Always appends to a
    candidate list the 45-degree moves not hit whose end octagon may be close:
    (item, frame row, frame col, k, start is a candidate, end is a candidate).
    Returns (n_nodes, n_moves, n_sites, n_cand, the arrays, grown where they had to be)."""
    cand = np.empty((64, 6), dtype=np.int64)
    oct_far = (clr - half - TOL) * (1.0 + 1e-9) + 1e-9  # (a bound, not a rule: kept generous)
    # per node of an item's window: 1 within thr, else bits 2 (octagon candidate) and 4 (far)
    scratch = np.empty(1024, dtype=np.uint8)
    nn = 0
    nm = 0
    ns = 0
    nc = 0
    thr = clr - TOL
    p = pitch
    far = thr + 1.5 * p
    for i in range(rects.shape[0]):
        x0, y0, x1, y1 = rects[i, 0], rects[i, 1], rects[i, 2], rects[i, 3]
        fx, fy = frame[i, 0], frame[i, 1]
        br, bc = base[i, 0], base[i, 1]
        lo_r, hi_r, lo_c, hi_c = clip[i, 0] - br, clip[i, 1] - br, clip[i, 2] - bc, clip[i, 3] - bc
        ly = lay[i]
        # node tests over the window of the moves' end nodes (each node ends several moves)
        r0, r1, c0, c1 = _window(x0, y0, x1, y1, fx, fy, p, clr + p, lo_r, hi_r, lo_c, hi_c)
        er0, er1, ec0, ec1 = r0, min(r1 + 1, hi_r), max(c0 - 1, lo_c), min(c1 + 1, hi_c)
        nr_, nc_ = er1 - er0, ec1 - ec0
        if nr_ * nc_ > scratch.shape[0]:
            scratch = np.empty(2 * nr_ * nc_, dtype=np.uint8)
        for r in range(er0, er1):
            y = fy + r * p
            gy = _gap(y, y, y0, y1)
            for c in range(ec0, ec1):
                x = fx + c * p
                gx = _gap(x, x, x0, x1)
                f = 0
                if _lt(gy, gx, thr):
                    f = 1
                else:
                    if half > 0.0 and _lt(gy, gx, reach) and \
                            _lt(max(gy - half, 0.0), max(gx - half, 0.0), oct_far):
                        f = 2  # its end octagon (inside the square of half side `half`) may come close
                    if not _lt(gy, gx, far):
                        f |= 4  # no move from here (at most 1.42 pitches long) comes within thr
                scratch[(r - er0) * nc_ + (c - ec0)] = f
        # nodes (their own window, as raster._nodes_near_rect)
        nr0, nr1, nc0, nc1 = _window(x0, y0, x1, y1, fx, fy, p, clr, lo_r, hi_r, lo_c, hi_c)
        for r in range(max(nr0, er0), min(nr1, er1)):
            for c in range(max(nc0, ec0), min(nc1, ec1)):
                if scratch[(r - er0) * nc_ + (c - ec0)] == 1:
                    if dense:
                        blocked[ly, r + br, c + bc] = True
                    else:
                        out_nodes = _grow(out_nodes, nn)
                        out_nodes[nn, 0] = i
                        out_nodes[nn, 1] = ly
                        out_nodes[nn, 2] = r + br
                        out_nodes[nn, 3] = c + bc
                        nn += 1
        # planar moves, one direction k = 0..3 from the start node
        for r in range(r0, r1):
            ay = fy + r * p
            for c in range(c0, c1):
                ax = fx + c * p
                fs = scratch[(r - er0) * nc_ + (c - ec0)]
                for k in range(4):
                    er = r + _DR4[k]
                    ec = c + _DC4[k]
                    if not (lo_r <= er < hi_r and lo_c <= ec < hi_c):
                        continue
                    fe = scratch[(er - er0) * nc_ + (ec - ec0)]
                    hit = fs == 1 or fe == 1
                    if not hit:
                        bx = fx + ec * p
                        by = fy + er * p
                        if (fs | fe) & 4:
                            pass
                        elif k % 2 == 0:
                            hit = _lt(_gap(min(ax, bx), max(ax, bx), x0, x1),
                                      _gap(min(ay, by), max(ay, by), y0, y1), thr)
                        else:
                            hit = _diag_lt(ax, ay, bx, by, x0, y0, x1, y1, thr)
                        if not hit and k % 2 == 1 and (fs | fe) & 2:
                            cand = _grow(cand, nc)
                            cand[nc, 0] = i
                            cand[nc, 1] = r
                            cand[nc, 2] = c
                            cand[nc, 3] = k
                            cand[nc, 4] = 1 if fs & 2 else 0
                            cand[nc, 5] = 1 if fe & 2 else 0
                            nc += 1
                    if hit:
                        if dense:
                            forbidden[ly, r + br, c + bc] |= np.uint16(1 << k)
                            forbidden[ly, er + br, ec + bc] |= np.uint16(1 << (k + 4))
                        else:
                            out_moves = _grow(out_moves, nm)
                            out_moves[nm, 0] = i
                            out_moves[nm, 1] = ly
                            out_moves[nm, 2] = r + br
                            out_moves[nm, 3] = c + bc
                            out_moves[nm, 4] = k
                            nm += 1
        # via sites
        for m in range(sites.shape[0]):
            s0, s1, s2, s3 = sites[m, 0], sites[m, 1], sites[m, 2], sites[m, 3]
            ext = max(max(abs(s0), abs(s1)), max(abs(s2), abs(s3)))
            sthr = site_clr[m] - TOL
            r0, r1, c0, c1 = _window(x0, y0, x1, y1, fx, fy, p, site_clr[m] + ext, lo_r, hi_r, lo_c, hi_c)
            for r in range(r0, r1):
                y = fy + r * p
                dy = _gap(y + s1, y + s3, y0, y1)
                for c in range(c0, c1):
                    x = fx + c * p
                    if _lt(dy, _gap(x + s0, x + s2, x0, x1), sthr):
                        if dense:
                            via_bad[site_pair[m], r + br, c + bc] = True
                        else:
                            out_sites = _grow(out_sites, ns)
                            out_sites[ns, 0] = i
                            out_sites[ns, 1] = site_pair[m]
                            out_sites[ns, 2] = r + br
                            out_sites[ns, 3] = c + bc
                            ns += 1
    return nn, nm, ns, nc, out_nodes, out_moves, out_sites, cand
