"""Rasterising geometry onto the routing grid: blocked nodes, forbidden moves and vias.

Geometry model (all lengths in um; w and s are the rules of the layer concerned, read from
`era_route.tech`, so every layer has its own):

* a wire is a polyline through node centres with width ``w`` and round ends/joins, so its
  copper is ``centreline.buffer(w / 2)``;
* a via at a node is its metal rectangles relative to the node (not necessarily square or
  centred): the bottom one on the lower layer, the top one on the upper layer; its cut,
  on the via layer, keeps the cut spacing from other cuts of that layer;
* copper of different nets, and copper and obstacles on the same layer, must be at least
  ``s`` apart (for an obstacle, the layer's spacing for a shape of its width, which a LEF
  spacing table raises for wide shapes); a distance ``d`` violates when ``d < required - TOL``.

Against foreign geometry ``F`` on a layer this gives three tests, each implemented once
below and used both for obstacles (`rasterise`) and for routed copper (`Stencils`):

* node blocked:       ``dist(node, F)    < s + w/2 - TOL``   (`nodes_near`)
* planar move banned: ``dist(segment, F) < s + w/2 - TOL``   (`moves_near`)
* via banned:         ``dist(metal, F)   < s - TOL``         (`rects_near`, per metal rectangle)

A 45-degree move is also banned when the *octagon* at either end node is closer than ``s``:
KLayout's LEF/DEF reader (and so a DEF the router writes, and its GDS, which draws the
same copper) draws each end of a 45-degree wire piece as the octagon circumscribing the round end (half width ``w/2`` across its flats,
corners ``w/2 / cos 22.5deg`` out; `end_octagons`). Routed 45-degree pieces carry those
octagons in their stencils too. Orthogonal pieces end flat in both files (extension 0),
inside the round ends, so they need nothing more.

Axis-aligned rectangles, nearly every shape of a real design, are rasterised many at a time
(`near_rects`, kernels in `rectk.py`) with the same closed form, in the same frames and with
the same arithmetic as the per-shape rectangle path, so the arrays are the same bits.

Routed copper is itself "centreline buffered by w/2" (or via metal), so against a routed
centreline the clearances become ``w + s`` (node / move) and ``s + w/2`` (via metal);
against routed via metal they are ``s + w/2`` (node / move) and ``s`` (via metal).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple, Sequence

import numpy as np
import shapely
from shapely.geometry import LineString, Point, box as shapely_box

from .grid import DIRS, DOWN, UP, GridGeometry, opposite
from .model import LAYER_DIRECTIONS, Design
from .tech import Tech, centre_clearance, centre_to_centre, edge_front, eol_fronts

TOL = 1e-6
# End-of-line fronts (`tech.eol_fronts`) are shrunk by EOL_SHRINK and tested at a clearance
# of EOL_SHRINK (copper) or w/2 + EOL_SHRINK (a centreline): with the "< clearance - TOL"
# rule of every test below, that flags copper overlapping a front by more than TOL.
EOL_SHRINK = 2.0 * TOL

_EMPTY2 = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))
_EMPTY3 = (np.zeros(0, dtype=np.int64),) * 3
_OPP = np.array([opposite(k) for k in range(8)], dtype=np.int64)


# --------------------------------------------------------------------------------------
# frames: a finite GridGeometry, or an unbounded grid used to compute stencils
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _InfiniteGrid:
    """An unbounded grid with node (0, 0) at the origin: offsets relative to a node."""

    pitch: float
    origin: tuple[float, float] = (0.0, 0.0)
    rows: int | None = None
    cols: int | None = None


def _xy(grid, rows, cols):
    return (grid.origin[0] + np.asarray(cols) * grid.pitch,
            grid.origin[1] + np.asarray(rows) * grid.pitch)


def _window(grid, bounds, margin: float) -> tuple[int, int, int, int]:
    """Row/col ranges [r0, r1) x [c0, c1) covering `bounds` expanded by `margin` (+1 node)."""
    x0, y0, x1, y1 = bounds
    p = grid.pitch
    ox, oy = grid.origin
    c0 = int(math.floor((x0 - margin - ox) / p)) - 1
    c1 = int(math.ceil((x1 + margin - ox) / p)) + 2
    r0 = int(math.floor((y0 - margin - oy) / p)) - 1
    r1 = int(math.ceil((y1 + margin - oy) / p)) + 2
    if grid.rows is not None:
        r0, r1 = max(r0, 0), min(r1, grid.rows)
        c0, c1 = max(c0, 0), min(c1, grid.cols)
    return r0, max(r1, r0), c0, max(c1, c0)


def _mesh(r0, r1, c0, c1):
    rr, cc = np.meshgrid(np.arange(r0, r1, dtype=np.int64), np.arange(c0, c1, dtype=np.int64),
                         indexing="ij")
    return rr.ravel(), cc.ravel()


def _window_moves(grid, r0, r1, c0, c1):
    """Undirected planar moves (k = 0..3) starting in the window, ends inside the grid."""
    rr, cc = _mesh(r0, r1, c0, c1)
    out_r, out_c, out_k = [], [], []
    for k in range(4):
        dr, dc = DIRS[k]
        er, ec = rr + dr, cc + dc
        if grid.rows is not None:
            ok = (er >= 0) & (er < grid.rows) & (ec >= 0) & (ec < grid.cols)
            out_r.append(rr[ok])
            out_c.append(cc[ok])
        else:
            out_r.append(rr)
            out_c.append(cc)
        out_k.append(np.full(out_r[-1].shape, k, dtype=np.int64))
    return np.concatenate(out_r), np.concatenate(out_c), np.concatenate(out_k)


def _both_directions(rows, cols, ks):
    er = rows + DIRS[ks, 0]
    ec = cols + DIRS[ks, 1]
    return (np.concatenate([rows, er]), np.concatenate([cols, ec]),
            np.concatenate([ks, _OPP[ks]]))


_TAN22 = math.sqrt(2.0) - 1.0  # tan(22.5 deg)
_OCT_UNIT = np.array([(1.0, _TAN22), (_TAN22, 1.0), (-_TAN22, 1.0), (-1.0, _TAN22), (-1.0, -_TAN22),
                      (-_TAN22, -1.0), (_TAN22, -1.0), (1.0, -_TAN22), (1.0, _TAN22)])
OCTAGON_GROWTH = 1.0 / math.cos(math.pi / 8.0)  # corner distance / half width of an end octagon


def end_octagons(x, y, half: float):
    """The octagons with flats at distance `half` (axis-aligned and at 45 degrees) centred on
    the points (x, y): how a 45-degree DEF wire of width 2*half ends (see the module doc)."""
    x = np.atleast_1d(np.asarray(x, dtype=float))
    y = np.atleast_1d(np.asarray(y, dtype=float))
    coords = np.stack([x, y], axis=-1)[:, None, :] + half * _OCT_UNIT[None, :, :]
    return shapely.polygons(coords)


def _octagon_ends(geom, grid, rows, cols, ks, hit, node_d, R0, C0, clearance, half):
    """Mark as near the diagonal moves not yet near whose end octagon (flats `half`) is at
    < clearance - half - TOL from geom. Only ends whose centre is within the octagon's
    corner reach can qualify, so shapely sees a thin ring of nodes, not the window."""
    diag = ~hit & (ks % 2 == 1)
    if not diag.any() or half <= 0.0:
        return
    reach = clearance - TOL + half * (OCTAGON_GROWTH - 1.0)
    er, ec = rows + DIRS[ks, 0], cols + DIRS[ks, 1]
    for r_, c_ in ((rows, cols), (er, ec)):
        cand = diag & ~hit & (node_d[r_ - R0, c_ - C0] < reach)
        if not cand.any():
            continue
        idx = np.nonzero(cand)[0]
        x, y = _xy(grid, r_[idx], c_[idx])
        d = shapely.distance(geom, end_octagons(x, y, half))
        hit[idx[d < clearance - half - TOL]] = True


# --------------------------------------------------------------------------------------
# axis-aligned rectangle fast path (closed form, numpy only)
# --------------------------------------------------------------------------------------


def rect_of(geom) -> tuple[float, float, float, float] | None:
    """(x0, y0, x1, y1) if `geom` is exactly an axis-aligned rectangle polygon, else None."""
    if geom is None or geom.is_empty or geom.geom_type != "Polygon":
        return None
    if len(geom.interiors):
        return None
    x0, y0, x1, y1 = geom.bounds
    if not (x1 > x0 and y1 > y0):
        return None
    xy = np.asarray(geom.exterior.coords)
    on_edge = (xy[:, 0] == x0) | (xy[:, 0] == x1) | (xy[:, 1] == y0) | (xy[:, 1] == y1)
    if not on_edge.all():
        return None
    if abs(geom.area - (x1 - x0) * (y1 - y0)) > 1e-12 * (x1 - x0) * (y1 - y0):
        return None
    return (x0, y0, x1, y1)


def _gap(lo, hi, b0, b1):
    """Gap between intervals [lo, hi] and [b0, b1] (0 when they overlap)."""
    return np.maximum(np.maximum(b0 - hi, lo - b1), 0.0)


def _pt_seg(px, py, ax, ay, bx, by):
    vx, vy = bx - ax, by - ay
    t = np.clip(((px - ax) * vx + (py - ay) * vy) / (vx * vx + vy * vy), 0.0, 1.0)
    return np.hypot(ax + t * vx - px, ay + t * vy - py)


def _seg_hits_box(ax, ay, bx, by, rect):
    """Liang-Barsky: does the closed segment meet the closed box?"""
    x0, y0, x1, y1 = rect
    t0 = np.zeros(ax.shape)
    t1 = np.ones(ax.shape)
    ok = np.ones(ax.shape, dtype=bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        for a, b, lo, hi in ((ax, bx, x0, x1), (ay, by, y0, y1)):
            d = b - a
            zero = d == 0
            ta = (lo - a) / d
            tb = (hi - a) / d
            t0 = np.maximum(t0, np.where(zero, -np.inf, np.minimum(ta, tb)))
            t1 = np.minimum(t1, np.where(zero, np.inf, np.maximum(ta, tb)))
            ok &= ~zero | ((a >= lo) & (a <= hi))
    return ok & (t0 <= t1)


def _seg_box_dist(ax, ay, bx, by, rect):
    """Distance from segments a-b to a box: 0 if they meet, else the min over vertex pairs."""
    x0, y0, x1, y1 = rect
    d = np.minimum(np.hypot(_gap(ax, ax, x0, x1), _gap(ay, ay, y0, y1)),
                   np.hypot(_gap(bx, bx, x0, x1), _gap(by, by, y0, y1)))
    for cx, cy in ((x0, y0), (x1, y0), (x1, y1), (x0, y1)):
        d = np.minimum(d, _pt_seg(cx, cy, ax, ay, bx, by))
    d[_seg_hits_box(ax, ay, bx, by, rect)] = 0.0
    return d


def _nodes_near_rect(rect, grid, clearance):
    r0, r1, c0, c1 = _window(grid, rect, clearance)
    if r1 <= r0 or c1 <= c0:
        return _EMPTY2
    rr = np.arange(r0, r1, dtype=np.int64)
    cc = np.arange(c0, c1, dtype=np.int64)
    x, y = _xy(grid, 0, cc)[0], _xy(grid, rr, 0)[1]
    dx = _gap(x, x, rect[0], rect[2])
    dy = _gap(y, y, rect[1], rect[3])
    d = np.hypot(dy[:, None], dx[None, :])
    ir, ic = np.nonzero(d < clearance - TOL)
    return rr[ir], cc[ic]


def _rects_near_rect(rect, grid, site, clearance):
    r0, r1, c0, c1 = _window(grid, rect, clearance + _extent(site))
    if r1 <= r0 or c1 <= c0:
        return _EMPTY2
    rr = np.arange(r0, r1, dtype=np.int64)
    cc = np.arange(c0, c1, dtype=np.int64)
    x, y = _xy(grid, 0, cc)[0], _xy(grid, rr, 0)[1]
    dx = _gap(x + site[0], x + site[2], rect[0], rect[2])
    dy = _gap(y + site[1], y + site[3], rect[1], rect[3])
    d = np.hypot(dy[:, None], dx[None, :])
    ir, ic = np.nonzero(d < clearance - TOL)
    return rr[ir], cc[ic]


def _move_window(grid, bounds, clearance):
    """Start-node window of the moves near `bounds`, and the node window holding their ends."""
    r0, r1, c0, c1 = _window(grid, bounds, clearance + grid.pitch)
    R0, R1, C0, C1 = r0, r1 + 1, c0 - 1, c1 + 1  # k = 0..3 go dr in {0,1}, dc in {-1,0,1}
    if grid.rows is not None:
        R1, C0, C1 = min(R1, grid.rows), max(C0, 0), min(C1, grid.cols)
    return (r0, r1, c0, c1), (R0, R1, C0, C1)


def _split_by_ends(rows, cols, ks, node_d, R0, C0, thr):
    """Moves with an end node already within the clearance are near (the segment contains
    that node); returns (hit mask, mask of the moves that still need a segment distance)."""
    ds = node_d[rows - R0, cols - C0]
    de = node_d[rows + DIRS[ks, 0] - R0, cols + DIRS[ks, 1] - C0]
    hit = (ds < thr) | (de < thr)
    return hit, ~hit


def _moves_near_rect(rect, grid, clearance, octagon=0.0):
    (r0, r1, c0, c1), (R0, R1, C0, C1) = _move_window(grid, rect, clearance)
    if r1 <= r0 or c1 <= c0:
        return _EMPTY3
    thr = clearance - TOL
    x = _xy(grid, 0, np.arange(C0, C1))[0]
    y = _xy(grid, np.arange(R0, R1), 0)[1]
    node_d = np.hypot(_gap(y, y, rect[1], rect[3])[:, None], _gap(x, x, rect[0], rect[2])[None, :])
    rows, cols, ks = _window_moves(grid, r0, r1, c0, c1)
    hit, todo = _split_by_ends(rows, cols, ks, node_d, R0, C0, thr)
    ir, ic, ik = rows[todo], cols[todo], ks[todo]
    ax, ay = _xy(grid, ir, ic)
    bx, by = _xy(grid, ir + DIRS[ik, 0], ic + DIRS[ik, 1])
    d = np.empty(ir.shape)
    s = (ik % 2) == 0
    # axis-aligned segments are degenerate boxes: box-box distance is separable
    d[s] = np.hypot(_gap(np.minimum(ax[s], bx[s]), np.maximum(ax[s], bx[s]), rect[0], rect[2]),
                    _gap(np.minimum(ay[s], by[s]), np.maximum(ay[s], by[s]), rect[1], rect[3]))
    s = ~s
    d[s] = _seg_box_dist(ax[s], ay[s], bx[s], by[s], rect)
    hit[np.nonzero(todo)[0][d < thr]] = True
    if octagon > 0.0:
        _octagon_ends(shapely_box(*rect), grid, rows, cols, ks, hit, node_d, R0, C0, clearance, octagon)
    return _both_directions(rows[hit], cols[hit], ks[hit])


# --------------------------------------------------------------------------------------
# general (shapely) path
# --------------------------------------------------------------------------------------


def nodes_near(geom, grid: GridGeometry, clearance: float, fast: bool = True):
    """(rows, cols) of nodes whose centre is at distance < clearance - TOL from `geom`.

    Only the window of nodes around geom.bounds (expanded by `clearance`) is examined.
    With `fast`, axis-aligned rectangles use an exact closed form instead of shapely.
    """
    if geom is None or geom.is_empty:
        return _EMPTY2
    if fast:
        rect = rect_of(geom)
        if rect is not None:
            return _nodes_near_rect(rect, grid, clearance)
    r0, r1, c0, c1 = _window(grid, geom.bounds, clearance)
    if r1 <= r0 or c1 <= c0:
        return _EMPTY2
    rr, cc = _mesh(r0, r1, c0, c1)
    x, y = _xy(grid, rr, cc)
    d = shapely.distance(geom, shapely.points(x, y))
    m = d < clearance - TOL
    return rr[m], cc[m]


def moves_near(geom, grid: GridGeometry, clearance: float, fast: bool = True, octagon: float = 0.0):
    """(rows, cols, ks) of planar moves whose segment is at distance < clearance - TOL.

    Both directions of each such segment are listed (k from one end, opposite(k) from the
    other); only moves with both ends inside the grid (for a finite grid). With `octagon`
    (the half width w/2 of the wire) a 45-degree move is also listed when the end octagon
    at either of its nodes is at < clearance - octagon - TOL (see the module docstring).
    """
    if geom is None or geom.is_empty:
        return _EMPTY3
    if fast:
        rect = rect_of(geom)
        if rect is not None:
            return _moves_near_rect(rect, grid, clearance, octagon)
    (r0, r1, c0, c1), (R0, R1, C0, C1) = _move_window(grid, geom.bounds, clearance)
    if r1 <= r0 or c1 <= c0:
        return _EMPTY3
    thr = clearance - TOL
    nr, nc = _mesh(R0, R1, C0, C1)
    node_d = shapely.distance(geom, shapely.points(*_xy(grid, nr, nc))).reshape(R1 - R0, C1 - C0)
    rows, cols, ks = _window_moves(grid, r0, r1, c0, c1)
    hit, todo = _split_by_ends(rows, cols, ks, node_d, R0, C0, thr)
    ir, ic, ik = rows[todo], cols[todo], ks[todo]
    ax, ay = _xy(grid, ir, ic)
    bx, by = _xy(grid, ir + DIRS[ik, 0], ic + DIRS[ik, 1])
    coords = np.stack([np.stack([ax, ay], axis=-1), np.stack([bx, by], axis=-1)], axis=1)
    d = shapely.distance(geom, shapely.linestrings(coords))
    hit[np.nonzero(todo)[0][d < thr]] = True
    if octagon > 0.0:
        _octagon_ends(geom, grid, rows, cols, ks, hit, node_d, R0, C0, clearance, octagon)
    return _both_directions(rows[hit], cols[hit], ks[hit])


def _extent(site) -> float:
    """How far a site rectangle (relative to its node) reaches from the node."""
    return max(abs(v) for v in site)


def square(half: float) -> tuple[float, float, float, float]:
    """The site rectangle of a square of half side `half` centred on its node."""
    return (-half, -half, half, half)


def rects_near(geom, grid: GridGeometry, site, clearance: float, fast: bool = True):
    """(rows, cols) of nodes whose axis-aligned rectangle `site` (x0, y0, x1, y1 relative to
    the node, e.g. a via's metal) is at distance < clearance - TOL from `geom`."""
    if geom is None or geom.is_empty:
        return _EMPTY2
    site = tuple(float(v) for v in site)
    if fast:
        rect = rect_of(geom)
        if rect is not None:
            return _rects_near_rect(rect, grid, site, clearance)
    r0, r1, c0, c1 = _window(grid, geom.bounds, clearance + _extent(site))
    if r1 <= r0 or c1 <= c0:
        return _EMPTY2
    rr, cc = _mesh(r0, r1, c0, c1)
    x, y = _xy(grid, rr, cc)
    if site[2] - site[0] > 1e-12 and site[3] - site[1] > 1e-12:  # (a denormal box makes GEOS divide by zero)
        shapes = shapely.box(x + site[0], y + site[1], x + site[2], y + site[3])
    else:
        shapes = shapely.points(x + (site[0] + site[2]) / 2.0, y + (site[1] + site[3]) / 2.0)
    d = shapely.distance(geom, shapes)
    m = d < clearance - TOL
    return rr[m], cc[m]


def squares_near(geom, grid: GridGeometry, half: float, clearance: float, fast: bool = True):
    """`rects_near` for the square of half side `half` centred on each node."""
    return rects_near(geom, grid, square(half), clearance, fast)


class Near(NamedTuple):
    """What one piece of geometry blocks: nodes (rows, cols), planar moves (rows, cols, ks,
    both directions) and, per requested site rectangle, via sites (rows, cols)."""

    nodes: tuple[np.ndarray, np.ndarray]
    moves: tuple[np.ndarray, np.ndarray, np.ndarray]
    squares: tuple[tuple[np.ndarray, np.ndarray], ...]


_PATTERNS: dict[tuple, Near] = {}
_PATTERNS_MAX = 4096
_RASTER_CACHE = 256  # rasterise's own cache of `near` results: entries ...
_RASTER_CACHE_WINDOW = 1024.0  # ... of shapes whose node window is at most this large


def near(geom, grid: GridGeometry, clearance: float, squares: Sequence[tuple] = (),
         cache: dict | None = None, octagon: float = 0.0) -> Near:
    """`nodes_near`, `moves_near` (with `octagon`) and, for each (site, clearance) in
    `squares`, `rects_near` of one geometry, clipped to the grid. A site is a rectangle
    relative to the node (a via's metal).

    The rules only see the geometry relative to the grid, so the result is computed once per
    shape and offset to the grid (on an unbounded grid) and translated: the many pins of one
    shape in a design cost one computation. Shapes whose coordinates agree to 1e-9 um share
    a result (far inside TOL). `cache` is the dict of results to use (default: one shared
    by every call, up to _PATTERNS_MAX entries).
    """
    patterns = _PATTERNS if cache is None else cache
    p = grid.pitch
    ox, oy = grid.origin
    x0, y0 = geom.bounds[:2]
    c0 = int(math.floor((x0 - ox) / p))
    r0 = int(math.floor((y0 - oy) / p))
    shift = np.array([ox + c0 * p, oy + r0 * p])
    local = shapely.get_coordinates(geom) - shift
    rings = ((len(geom.exterior.coords),) + tuple(len(r.coords) for r in geom.interiors)
             if geom.geom_type == "Polygon" else ())
    squares = tuple((tuple(a), c) for a, c in squares)
    key = (geom.geom_type, rings, p, clearance, octagon, squares, np.round(local, 9).tobytes())
    pat = patterns.get(key)
    if pat is None:
        shape = shapely.transform(geom, lambda xy: xy - shift)
        frame = _InfiniteGrid(p)
        pat = Near(nodes_near(shape, frame, clearance), moves_near(shape, frame, clearance, octagon=octagon),
                   tuple(rects_near(shape, frame, site, c) for site, c in squares))
        if len(patterns) >= _PATTERNS_MAX:
            patterns.clear()
        patterns[key] = pat
    R, C = grid.rows, grid.cols

    def inside(rr, cc):
        return (rr >= 0) & (rr < R) & (cc >= 0) & (cc < C)

    nr, nc = pat.nodes[0] + r0, pat.nodes[1] + c0
    ok = inside(nr, nc)
    mr, mc, mk = pat.moves[0] + r0, pat.moves[1] + c0, pat.moves[2]
    mok = inside(mr, mc) & inside(mr + DIRS[mk, 0], mc + DIRS[mk, 1])
    sq = []
    for sr, sc in pat.squares:
        sr, sc = sr + r0, sc + c0
        sok = inside(sr, sc)
        sq.append((sr[sok], sc[sok]))
    return Near((nr[ok], nc[ok]), (mr[mok], mc[mok], mk[mok]), tuple(sq))


# --------------------------------------------------------------------------------------
# many axis-aligned rectangles at once (the kernels of rectk.py)
# --------------------------------------------------------------------------------------


def rect_mask(geoms) -> np.ndarray:
    """`rect_of(g) is not None` for every geometry of an array, vectorised."""
    geoms = np.asarray(geoms, dtype=object)
    n = len(geoms)
    if n == 0:
        return np.zeros(0, dtype=bool)
    ok = (shapely.get_type_id(geoms) == 3) & (shapely.get_num_interior_rings(geoms) == 0)
    b = shapely.bounds(geoms)
    w, h = b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]
    with np.errstate(invalid="ignore"):
        ok &= (w > 0) & (h > 0)
    xy, idx = shapely.get_coordinates(geoms, return_index=True)
    bi = b[idx]
    on_edge = (xy[:, 0] == bi[:, 0]) | (xy[:, 0] == bi[:, 2]) | (xy[:, 1] == bi[:, 1]) | (xy[:, 1] == bi[:, 3])
    ok &= np.bincount(idx[~on_edge], minlength=n) == 0
    with np.errstate(invalid="ignore"):
        ok &= ~(np.abs(shapely.area(geoms) - w * h) > 1e-12 * w * h)
    return ok


class RectItems(NamedTuple):
    """Axis-aligned rectangles for the rectk kernels, each in a frame of its own: item i is
    `rects[i]` (x0, y0, x1, y1) in the coordinates of a frame whose node (0, 0) is at
    `frame[i]` and is grid node `base[i]` (row, col); it touches grid rows
    clip[i, 0]:clip[i, 1] and cols clip[i, 2]:clip[i, 3] only, on layer `lay[i]`."""

    rects: np.ndarray
    frame: np.ndarray
    base: np.ndarray
    clip: np.ndarray
    lay: np.ndarray

    @staticmethod
    def cat(parts: Sequence["RectItems"]) -> "RectItems":
        if not parts:
            return RectItems(np.zeros((0, 4)), np.zeros((0, 2)), np.zeros((0, 2), np.int64),
                             np.zeros((0, 4), np.int64), np.zeros(0, np.int64))
        return RectItems(*(np.ascontiguousarray(np.concatenate(a)) for a in zip(*parts)))


def local_items(bounds: np.ndarray, lay: np.ndarray, grid: GridGeometry) -> RectItems:
    """Rectangles (n, 4) in grid coordinates, each in the frame of the grid cell holding its
    lower-left corner (the frame `near` computes a shape in), clipped to the grid."""
    bounds = np.asarray(bounds, dtype=float).reshape(-1, 4)
    p = grid.pitch
    ox, oy = grid.origin
    c0 = np.floor((bounds[:, 0] - ox) / p).astype(np.int64)
    r0 = np.floor((bounds[:, 1] - oy) / p).astype(np.int64)
    sx, sy = ox + c0 * p, oy + r0 * p
    rects = np.stack([bounds[:, 0] - sx, bounds[:, 1] - sy, bounds[:, 2] - sx, bounds[:, 3] - sy], axis=1)
    n = len(bounds)
    clip = np.tile(np.array([0, grid.rows, 0, grid.cols], dtype=np.int64), (n, 1))
    return RectItems(rects, np.zeros((n, 2)), np.stack([r0, c0], axis=1), clip,
                     np.asarray(lay, dtype=np.int64).reshape(n))


def tile_items(bounds: np.ndarray, lay: np.ndarray, margins: np.ndarray, grid: GridGeometry) -> RectItems:
    """Rectangles (n, 4) in grid coordinates cut into the tiles `_tiles` gives for each
    (node window of the rectangle + its margin), each tile its own frame."""
    p = grid.pitch
    ox, oy = grid.origin
    rows: list[tuple] = []
    for (x0, y0, x1, y1), ly, m in zip(np.asarray(bounds, dtype=float).reshape(-1, 4).tolist(),
                                      np.asarray(lay).tolist(), np.asarray(margins).tolist()):
        r0, r1, c0, c1 = _window(grid, (x0, y0, x1, y1), m)
        for tr in range(r0, r1, _TILE):
            for tc in range(c0, c1, _TILE):
                rows.append((x0, y0, x1, y1, ox + tc * p, oy + tr * p, tr, tc,
                             tr, min(tr + _TILE + 1, r1), tc, min(tc + _TILE + 1, c1), ly))
    if not rows:
        return RectItems.cat([])
    a = np.array(rows, dtype=object)
    f = a[:, :6].astype(float)
    i = a[:, 6:].astype(np.int64)
    return RectItems(f[:, :4], f[:, 4:6], i[:, :2], i[:, 2:6], i[:, 6])


_NO_SITES = (np.zeros((0, 4)), np.zeros(0), np.zeros(0, dtype=np.int64))


def _octagon_hits(cand: np.ndarray, items: RectItems, pitch: float, clearance: float, half: float) -> np.ndarray:
    """Which candidate 45-degree moves (rectk._rects rows) an end octagon bans: the same
    GEOS distance as `_octagon_ends`, one call for all of them."""
    if not len(cand):
        return np.zeros(0, dtype=bool)
    i, r, c, k = cand[:, 0], cand[:, 1], cand[:, 2], cand[:, 3]
    er, ec = r + DIRS[k, 0], c + DIRS[k, 1]
    s, e = cand[:, 4] == 1, cand[:, 5] == 1
    u = np.concatenate([np.stack([i[s], r[s], c[s]], axis=1), np.stack([i[e], er[e], ec[e]], axis=1)])
    x = items.frame[u[:, 0], 0] + u[:, 2] * pitch
    y = items.frame[u[:, 0], 1] + u[:, 1] * pitch
    boxes = shapely.box(*items.rects[u[:, 0]].T)
    ok = shapely.distance(boxes, end_octagons(x, y, half)) < clearance - half - TOL
    hit = np.zeros(len(cand), dtype=bool)
    ns = int(s.sum())
    hit[np.nonzero(s)[0]] |= ok[:ns]
    hit[np.nonzero(e)[0]] |= ok[ns:]
    return hit


def near_rects(items: RectItems, grid: GridGeometry, clearance: float, sites: Sequence[tuple] = (),
               octagon: float = 0.0, out: tuple | None = None):
    """The rules of `near` for many rectangles at once (rectk.py): nodes and planar moves at
    < clearance - TOL (45-degree moves also by their end octagons of flats `octagon`), and
    for each (pair, site rectangle, site clearance) in `sites` the via sites of that pair
    whose rectangle is at < site clearance - TOL.

    With `out` = (blocked, forbidden, via_bad) ((L, R, C) bool, uint16 and (pairs, R, C)
    bool) it sets them in place (moves on both ends) and returns None; without, it returns
    (nodes (n, 4) item/layer/row/col, moves (m, 5) item/layer/row/col/k with k = 0..3 in one
    direction, via sites (s, 4) item/pair/row/col), with repeats."""
    from . import rectk

    if sites:
        st = (np.array([r for _, r, _ in sites], dtype=float).reshape(-1, 4),
              np.array([c for *_, c in sites], dtype=float), np.array([j for j, *_ in sites], dtype=np.int64))
    else:
        st = _NO_SITES
    dense = out is not None
    if dense:
        blocked, forbidden, via_bad = out
    else:
        blocked, forbidden, via_bad = _DUMMY_OUT
    reach = clearance - TOL + octagon * (OCTAGON_GROWTH - 1.0)
    nn, nm, ns, nc, on, om, osites, cand = rectk._rects(
        items.rects, items.frame, items.base, items.clip, items.lay, float(grid.pitch), float(clearance),
        float(octagon), float(reach), *st, dense, blocked, forbidden, via_bad,
        np.empty((0 if dense else 256, 4), dtype=np.int64), np.empty((0 if dense else 256, 5), dtype=np.int64),
        np.empty((0 if dense else 256, 4), dtype=np.int64))
    cand = cand[:nc]
    cand = cand[_octagon_hits(cand, items, grid.pitch, clearance, octagon)]
    lay = items.lay[cand[:, 0]]
    mr, mc = cand[:, 1] + items.base[cand[:, 0], 0], cand[:, 2] + items.base[cand[:, 0], 1]
    if dense:
        k = cand[:, 3]
        np.bitwise_or.at(forbidden, (lay, mr, mc), (np.uint16(1) << k.astype(np.uint16)).astype(np.uint16))
        np.bitwise_or.at(forbidden, (lay, mr + DIRS[k, 0], mc + DIRS[k, 1]),
                         (np.uint16(1) << (k + 4).astype(np.uint16)).astype(np.uint16))
        return None
    moves = np.concatenate([om[:nm], np.stack([cand[:, 0], lay, mr, mc, cand[:, 3]], axis=1)])
    return on[:nn], moves, osites[:ns]


_DUMMY_OUT = (np.zeros((1, 1, 1), dtype=bool), np.zeros((1, 1, 1), dtype=np.uint16), np.zeros((1, 1, 1), dtype=bool))


# --------------------------------------------------------------------------------------
# rasterising a design
# --------------------------------------------------------------------------------------


@dataclass(eq=False)
class Raster:
    """Static blockage of a design: `blocked[l, r, c]` and `forbidden[l, r, c]` (bit k set
    forbids leaving the node by move k; 8 = via up, 9 = via down)."""

    grid: GridGeometry
    blocked: np.ndarray  # bool (L, R, C)
    forbidden: np.ndarray  # uint16 (L, R, C)


def _die_masks(design: Design, grid: GridGeometry, tech: Tech):
    """Per layer, the nodes whose wire end leaves the die; per via pair, the sites where some
    metal of the via leaves the die (every site where the pair has no via)."""
    X0, Y0, X1, Y1 = design.die
    x = _xy(grid, 0, np.arange(grid.cols))[0]
    y = _xy(grid, np.arange(grid.rows), 0)[1]
    node_bad = []
    for ly in tech.layers:
        hw = ly.half
        col_bad = (x - X0 < hw - TOL) | (X1 - x < hw - TOL)
        row_bad = (y - Y0 < hw - TOL) | (Y1 - y < hw - TOL)
        node_bad.append(row_bad[:, None] | col_bad[None, :])
    via_bad = []
    for v in tech.vias:
        if v is None:
            via_bad.append(np.ones((grid.rows, grid.cols), dtype=bool))
            continue
        bad = np.zeros((grid.rows, grid.cols), dtype=bool)
        for r in (v.bottom, v.top):
            cb = (x + r[0] < X0 - TOL) | (x + r[2] > X1 + TOL)
            rb = (y + r[1] < Y0 - TOL) | (y + r[3] > Y1 + TOL)
            bad |= rb[:, None] | cb[None, :]
        via_bad.append(bad)
    return node_bad, via_bad


def via_sites(tech: Tech) -> list[list[tuple[int, tuple[float, float, float, float]]]]:
    """Per layer l, (pair j, metal rectangle) of each via with metal on l: the pair below
    (its top metal) first, then the pair above (its bottom metal)."""
    return [[(j, v.metal(l)) for j, v in tech.vias_on(l)] for l in range(len(tech.layers))]


def via_keepouts(tech: Tech) -> list[list[tuple[int, tuple[float, float, float, float], bool]]]:
    """Per layer l, (pair j, rectangle, is_front) of what a via with metal on l must keep
    foreign copper and obstacles out of: its metal (at the layer's spacing, is_front False)
    and then the end-of-line fronts of that metal, shrunk by EOL_SHRINK (overlap only, is_front
    True). Without an end-of-line rule these are `via_sites`."""
    out = []
    for l, sites in enumerate(via_sites(tech)):
        rule = tech.layers[l].end_of_line
        out.append([(j, r, False) for j, r in sites]
                   + [(j, f, True) for j, r in sites for f in eol_fronts(r, rule, EOL_SHRINK)])
    return out


def keepout_clearance(is_front: bool, spacing: float) -> float:
    """The clearance of a `via_keepouts` rectangle from foreign copper of `spacing`."""
    return EOL_SHRINK if is_front else spacing


#: planar moves (grid.DIRS numbering) each `Layer.directions` value allows
ALLOWED_MOVES = {
    "all": (0, 1, 2, 3, 4, 5, 6, 7),
    "manhattan": (0, 2, 4, 6),
    "horizontal": (0, 4),
    "vertical": (2, 6),
}
assert set(ALLOWED_MOVES) == set(LAYER_DIRECTIONS)


def direction_bits(directions: str) -> int:
    """Forbidden-move bits (planar moves 0..7) of a layer with `Layer.directions` = directions.

    Every allowed set is closed under reversal (k allowed iff opposite(k) is), and the mask
    goes on every node of the layer, so a move is banned from both of its ends, as the
    kernels read the bit of the node a move leaves."""
    allowed = ALLOWED_MOVES[directions]
    return sum(1 << k for k in range(8) if k not in allowed)


_TILE = 128  # nodes per side of the tiles a large shape is rasterised in (bounds temporaries)


def _tiles(grid: GridGeometry, bounds, margin: float):
    """(row0, col0, sub-grid) tiles covering the node window of `bounds` + margin. Each tile
    reaches one node into its neighbours, so every move between two nodes of the window
    lies wholly inside some tile (results in the overlap come twice; they are idempotent)."""
    r0, r1, c0, c1 = _window(grid, bounds, margin)
    ox, oy = grid.origin
    p = grid.pitch
    for tr in range(r0, r1, _TILE):
        for tc in range(c0, c1, _TILE):
            rows, cols = min(tr + _TILE + 1, r1) - tr, min(tc + _TILE + 1, c1) - tc
            yield tr, tc, GridGeometry(grid.layers, rows, cols, p, (ox + tc * p, oy + tr * p))


def _rasterise_rects(design: Design, grid: GridGeometry, tech: Tech, obstacles: list, cache: bool,
                     out: tuple) -> None:
    """Rasterise rectangle obstacles into out = (blocked, forbidden, via_bad) with the
    kernels, one call per (layer, clearance, spacing): as `rasterise`'s per-shape loop."""
    if not obstacles:
        return
    L = len(tech.layers)
    p = grid.pitch
    sites = via_keepouts(tech)
    b = shapely.bounds(np.array([ob.polygon for ob in obstacles], dtype=object))
    width = np.minimum(b[:, 2] - b[:, 0], b[:, 3] - b[:, 1])
    names = [ob.layer for ob in obstacles]
    index = {n: -1 if n is None else design.layer_index(n) for n in set(names)}
    one = np.array([index[n] for n in names], dtype=np.int64)
    every = np.nonzero(one < 0)[0]  # obstacles on every layer
    obi = np.concatenate([np.nonzero(one >= 0)[0], np.repeat(every, L)])
    lay = np.concatenate([one[one >= 0], np.tile(np.arange(L, dtype=np.int64), len(every))])
    # one kernel call per (layer, clearance, spacing): a spacing table makes it depend on the width
    groups: dict[tuple, list[np.ndarray]] = {}
    for l in np.unique(lay).tolist():
        on = np.nonzero(lay == l)[0]
        widths, inv = np.unique(width[obi[on]], return_inverse=True)
        inv = inv.reshape(-1)
        for u, w in enumerate(widths.tolist()):
            key = (l, tech.clear_centre(l, w), tech.spacing(l, w))
            groups.setdefault(key, []).append(on[inv == u])
    X0, Y0, X1, Y1 = design.die
    for (l, wire_clr, metal), parts in sorted(groups.items()):
        sel = np.sort(np.concatenate(parts))
        gb = b[obi[sel]]
        want = [(j, rect, keepout_clearance(front, metal)) for j, rect, front in sites[l]]
        reach = max([wire_clr] + [metal + _extent(r) for _, r, _ in want]) + 2.0 * p
        gx0, gy0, gx1, gy1 = gb.T
        window = ((gx1 - gx0 + 2.0 * reach) / p) * ((gy1 - gy0 + 2.0 * reach) / p)
        local = (window <= _RASTER_CACHE_WINDOW) & (X0 - reach <= gx0) & (Y0 - reach <= gy0) \
            & (gx1 <= X1 + reach) & (gy1 <= Y1 + reach)
        local &= cache
        lays = np.full(len(sel), l, dtype=np.int64)
        items = RectItems.cat([local_items(gb[local], lays[local], grid),
                               tile_items(gb[~local], lays[~local], np.full((~local).sum(), reach), grid)])
        near_rects(items, grid, wire_clr, want, octagon=tech.layers[l].half, out=out)


def rasterise(design: Design, grid: GridGeometry | None = None, *, cache: bool = True,
              fast: bool = True) -> Raster:
    """Blocked nodes and forbidden moves/vias from the design's obstacles and die, by the
    rules of each layer (`era_route.tech`; w, s are the layer's width and its spacing to a
    shape as wide as the obstacle, the shorter side of its bounding box):

    * node blocked if dist(node, obstacle) < s + w/2 - TOL or its wire disc leaves the die;
    * planar move forbidden (bit on both ends) if dist(segment, obstacle) < s + w/2 - TOL,
      or, for a 45-degree move, if the end octagon at either node is at < s - TOL;
    * via between layers i, i+1 forbidden if its metal rectangle on layer i (i+1) is at
      < s - TOL from an obstacle on that layer, or an obstacle overlaps an end-of-line front
      of that metal (`via_keepouts`), or some of its metal leaves the die: bit UP
      at (i, r, c), bit DOWN at (i+1, r, c). UP on the top layer, DOWN on the bottom one,
      and both bits of a layer pair without a via are always set;
    * the planar moves a layer's `directions` rule disallows (e.g. the diagonals on a
      "manhattan" layer) are forbidden on every node of that layer (`direction_bits`).

    With `cache` (the default) shapes near the die go through `near`, so equal shapes at
    equal offsets to the grid are computed once; `cache=False` computes every shape on the
    grid (the same result; the baseline of benchmarks/bench_layout.py).

    With `fast` (the default) the axis-aligned rectangles (`rect_mask`), nearly every shape
    of a real design, are rasterised all at once by the kernels of `rectk.py`, grouped by
    layer and rules, each in the frame the per-shape path would compute it in (its own
    grid cell, or its tiles), with the same arithmetic: the same arrays, bit for bit.
    `fast=False` sends every shape through the per-shape path (the reference).
    """
    if grid is None:
        grid = GridGeometry.of(design)
    tech = Tech.of(design)
    L, R, C = grid.shape
    blocked = np.zeros((L, R, C), dtype=bool)
    forbidden = np.zeros((L, R, C), dtype=np.uint16)
    if L == 0 or R == 0 or C == 0:
        return Raster(grid, blocked, forbidden)

    node_bad, via_bad = _die_masks(design, grid, tech)
    via_bad = np.stack(via_bad) if via_bad else np.zeros((0, R, C), dtype=bool)
    for lay in range(L):
        blocked[lay] |= node_bad[lay]
    sites = via_keepouts(tech)

    obstacles = list(design.obstacles)
    if fast and obstacles:  # axis-aligned rectangles: all at once (rectk.py)
        is_rect = rect_mask([ob.polygon for ob in obstacles])
        _rasterise_rects(design, grid, tech, [ob for ob, k in zip(obstacles, is_rect) if k], cache,
                         (blocked, forbidden, via_bad))
        obstacles = [ob for ob, k in zip(obstacles, is_rect) if not k]

    # Small shapes near the die go through `near` with a cache of this call's own, so the
    # many copies of one cell in a layout (obstacles_from) cost one computation. Large
    # shapes (whose result would make a large cache entry) and shapes reaching outside the
    # die (whose window `near` would not clip to the grid) are computed on the grid itself.
    # Cache memory: at most _RASTER_CACHE entries of <= _RASTER_CACHE_WINDOW nodes (~200 B each).
    X0, Y0, X1, Y1 = design.die
    patterns: dict = {}
    for ob in obstacles:
        geom = ob.polygon
        gx0, gy0, gx1, gy1 = geom.bounds
        ob_width = min(gx1 - gx0, gy1 - gy0)
        # layers with the same rules against this obstacle share one computation
        groups: dict[tuple, list[int]] = {}
        for lay in (range(L) if ob.layer is None else [design.layer_index(ob.layer)]):
            metal = tech.spacing(lay, ob_width)
            key = (tech.clear_centre(lay, ob_width), tech.layers[lay].half,
                   tuple((rect, keepout_clearance(front, metal)) for _, rect, front in sites[lay]))
            groups.setdefault(key, []).append(lay)
        for (wire_clr, half, want), lays in groups.items():
            reach = max([wire_clr] + [c + _extent(r) for r, c in want]) + 2.0 * grid.pitch
            window = ((gx1 - gx0 + 2.0 * reach) / grid.pitch) * ((gy1 - gy0 + 2.0 * reach) / grid.pitch)
            if cache and window <= _RASTER_CACHE_WINDOW and X0 - reach <= gx0 and Y0 - reach <= gy0 \
                    and gx1 <= X1 + reach and gy1 <= Y1 + reach:
                if len(patterns) >= _RASTER_CACHE:
                    patterns.clear()
                got = near(geom, grid, wire_clr, want, cache=patterns, octagon=half)
                parts = [(0, 0, got.nodes, got.moves, got.squares)]
            else:  # tile by tile: the temporary arrays stay small however large the shape
                parts = ((r0, c0, nodes_near(geom, sub, wire_clr), moves_near(geom, sub, wire_clr, octagon=half),
                          tuple(rects_near(geom, sub, r, c) for r, c in want))
                         for r0, c0, sub in _tiles(grid, geom.bounds, reach))
            for r0, c0, (rr, cc), (mr, mc, mk), squares in parts:
                rr, cc, mr, mc = rr + r0, cc + c0, mr + r0, mc + c0
                bits = (np.uint16(1) << mk.astype(np.uint16)).astype(np.uint16)
                for lay in lays:
                    blocked[lay, rr, cc] = True
                    np.bitwise_or.at(forbidden[lay], (mr, mc), bits)
                    for (j, _, _), (vr, vc) in zip(sites[lay], squares):
                        via_bad[j][vr + r0, vc + c0] = True

    for i in range(L - 1):
        forbidden[i][via_bad[i]] |= np.uint16(1 << UP)
        forbidden[i + 1][via_bad[i]] |= np.uint16(1 << DOWN)
    forbidden[L - 1] |= np.uint16(1 << UP)
    forbidden[0] |= np.uint16(1 << DOWN)
    for lay, layer in enumerate(tech.layers):
        bits = direction_bits(layer.directions)
        if bits:
            forbidden[lay] |= np.uint16(bits)
    return Raster(grid, blocked, forbidden)


# --------------------------------------------------------------------------------------
# stencils: grid-exact halos around routed copper
# --------------------------------------------------------------------------------------


def _offsets2(res) -> np.ndarray:
    rr, cc = res
    a = np.stack([rr, cc], axis=1).astype(np.int64).reshape(-1, 2)
    return np.unique(a, axis=0) if len(a) else a


def _offsets3(res) -> np.ndarray:
    rr, cc, kk = res
    a = np.stack([rr, cc, kk], axis=1).astype(np.int64).reshape(-1, 3)
    return np.unique(a, axis=0) if len(a) else a


_NO_OFFSETS2 = np.zeros((0, 2), dtype=np.int64)
_NO_OFFSETS3 = np.zeros((0, 3), dtype=np.int64)


@dataclass(frozen=True, eq=False)
class LayerStencils:
    """What routed wire copper on one layer (width w, spacing s) blocks, as offsets from the
    routed node. Side 0 of a via list is the pair below the layer (its top metal lies on the
    layer), side 1 the pair above (its bottom metal); an absent pair has no offsets.

    For a routed unit segment from (0, 0) along planar move k (a 45-degree one with its end
    octagons, see the module docstring):
      seg_nodes[k]        (n, 2) (dr, dc): node centre at < w + s - TOL from the segment;
      seg_moves[k]        (m, 3) (dr, dc, k'): move from (dr, dc) along k' at < w + s - TOL;
      seg_vias[side][k]   (n, 2): via site whose metal on this layer is at < s + w/2 - TOL.
    For a routed single node (a round wire end): node_nodes, node_moves, node_vias[side].
    For the end of a path whose last orthogonal move was k (k = 0, 2, 4, 6, as end_*[k // 2]):
    the DEF draws it flat at the node, a line end where the layer has an end-of-line rule
    wider than w, so foreign copper keeps out of its front (`tech.eol_fronts`):
      end_nodes[i], end_moves[i], end_vias[side][i]; empty without such a rule.
    """

    seg_nodes: tuple
    seg_moves: tuple
    seg_vias: tuple
    node_nodes: np.ndarray
    node_moves: np.ndarray
    node_vias: tuple
    end_nodes: tuple = ()
    end_moves: tuple = ()
    end_vias: tuple = ((), ())


@dataclass(frozen=True, eq=False)
class MetalStencils:
    """What one metal rectangle of a routed via blocks on its layer: nodes and moves (the
    layer's s + w/2 from the rectangle) and, per side as in LayerStencils, via sites whose
    metal on the layer is at < s - TOL."""

    nodes: np.ndarray
    moves: np.ndarray
    vias: tuple


@dataclass(frozen=True, eq=False)
class Stencils:
    """Offsets (relative to the routed node / segment start) that routed copper blocks, for
    every layer and via pair of one technology on one pitch (`Stencils.of`).

    `layers[l]`: wire stencils of layer l; `vias[j]`: (on layer j, on layer j+1) metal
    stencils of the via joining j and j+1, None where there is none; `cuts[j]`: the sites of
    vias of the same pair whose cut comes closer than the cut spacing."""

    pitch: float
    layers: tuple
    vias: tuple
    cuts: tuple

    @property
    def n_layers(self) -> int:
        return len(self.layers)

    @classmethod
    def of(cls, tech: Tech, pitch: float) -> "Stencils":
        """The stencils of `tech` on a grid of `pitch`."""
        rules = tuple((ly.width, ly.spacing, ly.end_of_line) for ly in tech.layers)
        vias = tuple(None if v is None else (v.bottom, v.top, v.cut, v.cut_spacing) for v in tech.vias)
        return _build_stencils(float(pitch), rules, vias)

    @classmethod
    def build(cls, pitch: float, wire_width: float, spacing: float,
              via_sizes: Sequence[float] = ()) -> "Stencils":
        """Uniform rules: len(via_sizes) + 1 layers of one width and spacing, joined by square
        vias of the given sizes (the stencils of a design that states only `rules`)."""
        w, s = float(wire_width), float(spacing)
        rules = ((w, s, None),) * (len(via_sizes) + 1)
        vias = tuple((square(v / 2.0), square(v / 2.0), square(v / 2.0), 0.0) for v in map(float, via_sizes))
        return _build_stencils(float(pitch), rules, vias)


def routed_segment(k: int, pitch: float) -> LineString:
    """The centreline of a routed unit segment from (0, 0) along planar move k (local frame)."""
    dr, dc = DIRS[k]
    return LineString([(0.0, 0.0), (float(dc) * pitch, float(dr) * pitch)])


def routed_via(size: float) -> "shapely.Polygon":
    a = size / 2.0
    return shapely_box(-a, -a, a, a)


def _rotated2(a: np.ndarray) -> np.ndarray:
    """Node offsets turned by 90 degrees (planar move k becomes k + 2), sorted as `_offsets2`."""
    return np.unique(np.stack([a[:, 1], -a[:, 0]], axis=1), axis=0) if len(a) else a


def _rotated3(a: np.ndarray) -> np.ndarray:
    """Move offsets (dr, dc, k') turned by 90 degrees, sorted as `_offsets3`."""
    return np.unique(np.stack([a[:, 1], -a[:, 0], (a[:, 2] + 2) % 8], axis=1), axis=0) if len(a) else a


@lru_cache(maxsize=64)
def _segment_stencils(pitch: float, w: float, s: float, direct: bool = False) -> tuple[tuple, tuple]:
    """(seg_nodes, seg_moves) of `LayerStencils` for wire width w and spacing s: the nodes
    and moves a routed unit segment (a 45-degree one with its end octagons) blocks.

    They depend on w and s alone, and the square grid with its octagons turns into itself
    by 90 degrees, so moves 0 and 1 are computed and 2..7 are their turns; `direct`
    computes all eight (what the tests compare the turns with)."""
    g = _InfiniteGrid(pitch)
    wire_wire = centre_to_centre(w, s)  # centreline vs centreline
    wire_via = centre_clearance(w, s)  # centreline (or octagon copper) vs centreline
    r = w / 2.0
    nodes, moves = [], []
    for k in range(8):
        if k >= 2 and not direct:
            nodes.append(_rotated2(nodes[k - 2]))
            moves.append(_rotated3(moves[k - 2]))
            continue
        seg = routed_segment(k, pitch)
        got_n, got_m = nodes_near(seg, g, wire_wire, fast=False), moves_near(seg, g, wire_wire, False, r)
        if k % 2:  # its end octagons: copper, so at the copper clearance
            octs = shapely.union_all(end_octagons(*np.asarray(seg.coords).T, r))
            got_n = tuple(np.concatenate(x) for x in zip(got_n, nodes_near(octs, g, wire_via, fast=False)))
            got_m = tuple(np.concatenate(x) for x in zip(got_m, moves_near(octs, g, wire_via, False, r)))
        nodes.append(_offsets2(got_n))
        moves.append(_offsets3(got_m))
    return tuple(nodes), tuple(moves)


def _layer_stencils(g, w: float, s: float, eol, sides) -> LayerStencils:
    wire_wire = centre_to_centre(w, s)  # centreline vs centreline
    wire_via = centre_clearance(w, s)  # centreline vs via metal
    via_via = s
    r = w / 2.0
    # a via site is banned by its metal's clearance and by copper overlapping its metal's
    # end-of-line fronts: (rectangle, clearance from a centreline, from copper)
    keep = [None if site is None else [(site, wire_via, via_via)]
            + [(f, r + EOL_SHRINK, EOL_SHRINK) for f in eol_fronts(site, eol, EOL_SHRINK)] for site in sides]
    segs = [routed_segment(k, g.pitch) for k in range(8)]
    # a routed 45-degree piece also has its end octagons (copper polygons: clearance s + w/2
    # to a new centreline, s to via metal)
    octs = [shapely.union_all(end_octagons(*np.asarray(g_.coords).T, r)) if k % 2 else None
            for k, g_ in enumerate(segs)]

    def site_offsets(parts, line, copper):
        """Via sites whose keep-out `parts` a centreline `line` (with its copper `copper`
        of a 45-degree piece's end octagons, or None) reaches."""
        if parts is None:
            return _NO_OFFSETS2
        got = [rects_near(line, g, rect, c_line, fast=False) for rect, c_line, _ in parts]
        if copper is not None:
            got += [rects_near(copper, g, rect, c_cu, fast=False) for rect, _, c_cu in parts]
        return _offsets2(tuple(np.concatenate(a) for a in zip(*got)))

    seg_nodes, seg_moves = _segment_stencils(g.pitch, w, s)
    seg_vias = tuple(tuple(site_offsets(parts, segs[k], octs[k]) for k in range(8)) for parts in keep)
    pt = Point(0.0, 0.0)
    fronts = [end_front(k, w, eol) for k in (0, 2, 4, 6)]
    return LayerStencils(seg_nodes, seg_moves, seg_vias,
                         _offsets2(nodes_near(pt, g, wire_wire, fast=False)),
                         _offsets3(moves_near(pt, g, wire_wire, False, r)),
                         tuple(site_offsets(parts, pt, None) for parts in keep),
                         tuple(_NO_OFFSETS2 if f is None else _offsets2(nodes_near(f, g, r + EOL_SHRINK, fast=False))
                               for f in fronts),
                         tuple(_NO_OFFSETS3 if f is None else _offsets3(moves_near(f, g, r + EOL_SHRINK, False, r))
                               for f in fronts),
                         tuple(tuple(_NO_OFFSETS2 if f is None or site is None
                                     else _offsets2(rects_near(f, g, site, EOL_SHRINK, fast=False)) for f in fronts)
                               for site in sides))


def end_front(k: int, w: float, eol) -> "shapely.Polygon | None":
    """The end-of-line front (shrunk by EOL_SHRINK) of a wire of width w that ends flat at
    node (0, 0) after the orthogonal move k, or None where that end is no line end."""
    if eol is None or w >= eol.width:
        return None
    dr, dc = DIRS[k]
    h = w / 2.0
    side = {(0, 1): "right", (0, -1): "left", (1, 0): "top", (-1, 0): "bottom"}[(int(dr), int(dc))]
    return shapely_box(*edge_front(side, 0.0, -h, h, eol, EOL_SHRINK))


def _metal_stencils(g, metal, w: float, s: float, eol, sides) -> MetalStencils:
    """Via metal blocks what comes within the layer's spacing of it, and what overlaps its
    end-of-line fronts; a foreign via site is also banned where this metal overlaps one of
    that via's fronts."""
    q = shapely_box(*metal)
    clr = centre_clearance(w, s)
    r = w / 2.0
    fronts = [shapely_box(*f) for f in eol_fronts(metal, eol, EOL_SHRINK)]
    nodes = [nodes_near(q, g, clr, fast=False)] + [nodes_near(f, g, r + EOL_SHRINK, fast=False) for f in fronts]
    moves = [moves_near(q, g, clr, False, r)] + [moves_near(f, g, r + EOL_SHRINK, False, r) for f in fronts]

    def vias(a):
        if a is None:
            return _NO_OFFSETS2
        got = [rects_near(q, g, a, s, fast=False)] + [rects_near(f, g, a, EOL_SHRINK, fast=False) for f in fronts]
        got += [rects_near(q, g, fa, EOL_SHRINK, fast=False) for fa in eol_fronts(a, eol, EOL_SHRINK)]
        return _offsets2(tuple(np.concatenate(x) for x in zip(*got)))

    return MetalStencils(_offsets2(tuple(np.concatenate(x) for x in zip(*nodes))),
                         _offsets3(tuple(np.concatenate(x) for x in zip(*moves))),
                         tuple(vias(a) for a in sides))


@lru_cache(maxsize=64)
def _build_stencils(pitch: float, rules: tuple, vias: tuple) -> Stencils:
    """rules[l] = (width, spacing, end-of-line rule or None) of layer l; vias[j] = (bottom,
    top, cut, cut_spacing) of the via joining layers j and j+1, or None."""
    g = _InfiniteGrid(pitch)
    L = len(rules)

    def metal_on(j, lay):
        if not 0 <= j < len(vias) or vias[j] is None:
            return None
        return vias[j][0] if lay == j else vias[j][1]

    sides = [(metal_on(lay - 1, lay), metal_on(lay, lay)) for lay in range(L)]
    layers = tuple(_layer_stencils(g, w, s, eol, sides[lay]) for lay, (w, s, eol) in enumerate(rules))
    out_vias, cuts = [], []
    for j, v in enumerate(vias):
        if v is None:
            out_vias.append(None)
            cuts.append(_NO_OFFSETS2)
            continue
        bottom, top, cut, cut_spacing = v
        out_vias.append(tuple(_metal_stencils(g, metal, *rules[lay], sides[lay])
                              for metal, lay in ((bottom, j), (top, j + 1))))
        cuts.append(_offsets2(rects_near(shapely_box(*cut), g, cut, cut_spacing, fast=False))
                    if cut_spacing > 0 else _NO_OFFSETS2)
    return Stencils(pitch, layers, tuple(out_vias), tuple(cuts))


# --------------------------------------------------------------------------------------
# applying stencils
# --------------------------------------------------------------------------------------


def apply_offsets(rows, cols, offsets, shape) -> np.ndarray:
    """Unique flat indices (r * C + c) of every node (rows[i] + dr, cols[i] + dc) for every
    base node i and offset (dr, dc), clipped to the (R, C) grid `shape`."""
    R, C = shape[-2], shape[-1]
    rows = np.asarray(rows, dtype=np.int64).reshape(-1, 1)
    cols = np.asarray(cols, dtype=np.int64).reshape(-1, 1)
    offsets = np.asarray(offsets, dtype=np.int64).reshape(-1, 2)
    r = (rows + offsets[None, :, 0]).ravel()
    c = (cols + offsets[None, :, 1]).ravel()
    ok = (r >= 0) & (r < R) & (c >= 0) & (c < C)
    return np.unique(r[ok] * C + c[ok])


def apply_move_offsets(rows, cols, offsets, shape) -> tuple[np.ndarray, np.ndarray]:
    """(flat start index r * C + c, k) of every move (rows[i] + dr, cols[i] + dc, k) for every
    base node i and offset (dr, dc, k), keeping only moves with both ends in the grid; unique."""
    R, C = shape[-2], shape[-1]
    rows = np.asarray(rows, dtype=np.int64).reshape(-1, 1)
    cols = np.asarray(cols, dtype=np.int64).reshape(-1, 1)
    offsets = np.asarray(offsets, dtype=np.int64).reshape(-1, 3)
    r = (rows + offsets[None, :, 0]).ravel()
    c = (cols + offsets[None, :, 1]).ravel()
    k = np.broadcast_to(offsets[None, :, 2], (rows.shape[0], offsets.shape[0])).ravel()
    er, ec = r + DIRS[k, 0], c + DIRS[k, 1]
    ok = ((r >= 0) & (r < R) & (c >= 0) & (c < C) & (er >= 0) & (er < R) & (ec >= 0) & (ec < C))
    code = np.unique((r[ok] * C + c[ok]) * 16 + k[ok])
    return code // 16, code % 16


class Halo(NamedTuple):
    """What a routed path blocks for other nets, as flat indices into (L, R, C).

    `nodes`: blocked nodes; (`move_index`, `move_k`): forbidden moves, k = 0..9 (via bits
    8/9 mark vias whose square would be too close on either layer they join)."""

    nodes: np.ndarray
    move_index: np.ndarray
    move_k: np.ndarray


def path_moves(path) -> tuple[np.ndarray, np.ndarray]:
    """Move numbers (0..9) between consecutive nodes of an (n, 3) (layer, row, col) path and
    a bool mask of which are planar. Raises ValueError on a non-adjacent step."""
    p = np.asarray(path, dtype=np.int64).reshape(-1, 3)
    d = np.diff(p, axis=0)
    ks = np.full(len(d), -1, dtype=np.int64)
    for k in range(8):
        ks[(d[:, 0] == 0) & (d[:, 1] == DIRS[k, 0]) & (d[:, 2] == DIRS[k, 1])] = k
    ks[(d[:, 0] == 1) & (d[:, 1] == 0) & (d[:, 2] == 0)] = UP
    ks[(d[:, 0] == -1) & (d[:, 1] == 0) & (d[:, 2] == 0)] = DOWN
    if (ks < 0).any():
        i = int(np.nonzero(ks < 0)[0][0])
        raise ValueError(f"path step {i} from {tuple(p[i])} to {tuple(p[i + 1])} is not a move")
    return ks, ks < 8


def path_ends(p: np.ndarray, ks: np.ndarray, planar: np.ndarray) -> list[tuple[np.ndarray, int]]:
    """(node, k) of each end of a path that ends in an orthogonal planar piece: the end
    node, and the move pointing out of the wire there (its front's direction)."""
    out = []
    if len(p) >= 2:
        if planar[0] and ks[0] % 2 == 0:
            out.append((p[0], int(opposite(int(ks[0])))))
        if planar[-1] and ks[-1] % 2 == 0:
            out.append((p[-1], int(ks[-1])))
    return out


def path_halo(path, stencils: Stencils, shape) -> Halo:
    """Everything the copper of a routed path (sequence of (layer, row, col) nodes, one move
    apart) blocks, for nets other than its own. `shape` is (L, R, C) with L the stencils'
    layer count. Includes the path's own nodes/moves."""
    L, R, C = shape
    RC = R * C
    if L != stencils.n_layers:
        raise ValueError(f"the stencils have {stencils.n_layers} layer(s), the grid {L}")
    p = np.asarray(path, dtype=np.int64).reshape(-1, 3)
    nodes: list[np.ndarray] = []
    mflat: list[np.ndarray] = []
    mk: list[np.ndarray] = []
    if len(p) == 0:
        z = np.zeros(0, dtype=np.int64)
        return Halo(z, z, z)
    ks, planar = path_moves(p)

    def forbid_vias(i, rows, cols, offsets):
        v = apply_offsets(rows, cols, offsets, (R, C))
        mflat.extend([i * RC + v, (i + 1) * RC + v])
        mk.extend([np.full(len(v), UP, dtype=np.int64), np.full(len(v), DOWN, dtype=np.int64)])

    def emit(lay, rows, cols, node_off, move_off, via_offs):
        nodes.append(lay * RC + apply_offsets(rows, cols, node_off, (R, C)))
        f, k = apply_move_offsets(rows, cols, move_off, (R, C))
        mflat.append(lay * RC + f)
        mk.append(k)
        for side, i in enumerate((lay - 1, lay)):  # via pairs with metal on this layer
            if 0 <= i < L - 1:
                forbid_vias(i, rows, cols, via_offs[side])

    # planar segments, grouped by layer and direction
    starts = p[:-1][planar]
    sk = ks[planar]
    for lay in np.unique(starts[:, 0]) if len(starts) else []:
        on = starts[:, 0] == lay
        ls = stencils.layers[int(lay)]
        for k in np.unique(sk[on]):
            sel = on & (sk == k)
            emit(int(lay), starts[sel, 1], starts[sel, 2], ls.seg_nodes[k], ls.seg_moves[k],
                 (ls.seg_vias[0][k], ls.seg_vias[1][k]))

    # vias: the metal on both layers, the cut, and the wire end at the via node on each layer
    vsel = ~planar
    if vsel.any():
        a = p[:-1][vsel]
        b = p[1:][vsel]
        lower = np.minimum(a[:, 0], b[:, 0])
        for j in np.unique(lower):
            j = int(j)
            at = lower == j
            rr, cc = a[at, 1], a[at, 2]
            if j >= len(stencils.vias) or stencils.vias[j] is None:
                raise ValueError(f"no via for layers {j}-{j + 1}")
            for t, lay in ((0, j), (1, j + 1)):
                ms = stencils.vias[j][t]
                emit(lay, rr, cc, ms.nodes, ms.moves, ms.vias)
            forbid_vias(j, rr, cc, stencils.cuts[j])
        ends = np.concatenate([a, b])
    else:
        ends = np.zeros((0, 3), dtype=np.int64)
    if len(p) == 1:
        ends = np.concatenate([ends, p])
    if len(ends):
        ends = np.unique(ends, axis=0)
        for lay in np.unique(ends[:, 0]):
            on = ends[:, 0] == lay
            ls = stencils.layers[int(lay)]
            emit(int(lay), ends[on, 1], ends[on, 2], ls.node_nodes, ls.node_moves, ls.node_vias)
    # the flat ends of the path's first and last pieces (orthogonal ones only)
    for node, k in path_ends(p, ks, planar):
        ls = stencils.layers[int(node[0])]
        if ls.end_nodes:
            i = k // 2
            emit(int(node[0]), node[1:2], node[2:3], ls.end_nodes[i], ls.end_moves[i],
                 (ls.end_vias[0][i], ls.end_vias[1][i]))

    node_idx = np.unique(np.concatenate(nodes)) if nodes else np.zeros(0, dtype=np.int64)
    if mflat:
        code = np.unique(np.concatenate(mflat) * 16 + np.concatenate(mk))
        return Halo(node_idx, code // 16, code % 16)
    z = np.zeros(0, dtype=np.int64)
    return Halo(node_idx, z, z)
