"""Tests of era_route.raster: geometry -> blocked nodes / forbidden moves, and stencils."""

from __future__ import annotations


import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings, strategies as st
from shapely.geometry import LineString, Point, Polygon, box

from era_route import raster
from era_route.grid import DIRS, DOWN, UP, GridGeometry, opposite
from era_route.model import Design, GridSpec, Layer, Obstacle, Rules, ViaDef
from era_route.raster import (
    TOL,
    Stencils,
    apply_move_offsets,
    apply_offsets,
    moves_near,
    nodes_near,
    path_halo,
    rasterise,
    rect_of,
    squares_near,
)

SETTINGS = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


# ------------------------------------------------------------------------------------
# brute force references: one shapely call per node / move / square, whole grid
# ------------------------------------------------------------------------------------


def xy(grid, r, c):
    return (grid.origin[0] + c * grid.pitch, grid.origin[1] + r * grid.pitch)


def brute_nodes(geom, grid, clr):
    out = set()
    for r in range(grid.rows):
        for c in range(grid.cols):
            if geom.distance(Point(*xy(grid, r, c))) < clr - TOL:
                out.add((r, c))
    return out


def brute_moves(geom, grid, clr):
    out = set()
    for r in range(grid.rows):
        for c in range(grid.cols):
            for k in range(8):
                er, ec = r + DIRS[k][0], c + DIRS[k][1]
                if not (0 <= er < grid.rows and 0 <= ec < grid.cols):
                    continue
                seg = LineString([xy(grid, r, c), xy(grid, er, ec)])
                if geom.distance(seg) < clr - TOL:
                    out.add((r, c, k))
    return out


def brute_squares(geom, grid, half, clr):
    out = set()
    for r in range(grid.rows):
        for c in range(grid.cols):
            x, y = xy(grid, r, c)
            if geom.distance(box(x - half, y - half, x + half, y + half)) < clr - TOL:
                out.add((r, c))
    return out


def as_set(*arrays):
    return set(zip(*(a.tolist() for a in arrays)))


# ------------------------------------------------------------------------------------
# strategies
# ------------------------------------------------------------------------------------

# rounded so Hypothesis does not feed denormal coordinates (GEOS then divides by ~0)
coord = st.floats(-3.0, 12.0, allow_nan=False, allow_infinity=False).map(lambda v: round(v, 5))
size = st.floats(0.05, 5.0, allow_nan=False, allow_infinity=False).map(lambda v: round(v, 5))
nice = st.integers(-30, 120).map(lambda i: i / 10.0)  # 0.1-grid coordinates: exact touches


@st.composite
def grids(draw):
    pitch = draw(st.sampled_from([0.5, 0.7, 1.0, 1.3]))
    ox = round(draw(st.floats(-1.0, 1.0)), 5)
    oy = round(draw(st.floats(-1.0, 1.0)), 5)
    return GridGeometry(1, draw(st.integers(1, 11)), draw(st.integers(1, 11)), pitch, (ox, oy))


@st.composite
def rects(draw):
    if draw(st.booleans()):
        x0, y0 = draw(nice), draw(nice)
        w = draw(st.integers(1, 40)) / 10.0
        h = draw(st.integers(1, 40)) / 10.0
    else:
        x0, y0, w, h = draw(coord), draw(coord), draw(size), draw(size)
    return box(x0, y0, x0 + w, y0 + h)


@st.composite
def polygons(draw):
    kind = draw(st.sampled_from(["hull", "rotated", "ell", "rect", "line", "point"]))
    if kind == "rect":
        return draw(rects())
    if kind == "hull":
        pts = draw(st.lists(st.tuples(coord, coord), min_size=3, max_size=6))
        g = shapely.MultiPoint(pts).convex_hull
        return g  # may degenerate into a line or point: still valid geometry
    if kind == "rotated":
        r = draw(rects())
        return shapely.affinity.rotate(r, draw(st.floats(0, 90).map(lambda v: round(v, 3))), origin="centroid")
    if kind == "ell":
        a, b = draw(rects()), draw(rects())
        return a.union(b)
    if kind == "line":
        pts = draw(st.lists(st.tuples(coord, coord), min_size=2, max_size=4))
        return LineString(pts)
    return Point(draw(coord), draw(coord))


clearances = st.floats(0.05, 2.5, allow_nan=False).map(lambda v: round(v, 5))
halves = st.floats(0.0, 1.0).map(lambda v: round(v, 5))


# ------------------------------------------------------------------------------------
# (a) low-level functions equal brute force
# ------------------------------------------------------------------------------------


@SETTINGS
@given(polygons(), grids(), clearances)
def test_nodes_near_brute(geom, grid, clr):
    for fast in (True, False):
        assert as_set(*nodes_near(geom, grid, clr, fast=fast)) == brute_nodes(geom, grid, clr)


@SETTINGS
@given(polygons(), grids(), clearances)
def test_moves_near_brute(geom, grid, clr):
    for fast in (True, False):
        got = moves_near(geom, grid, clr, fast=fast)
        lst = list(zip(*(a.tolist() for a in got)))
        assert len(lst) == len(set(lst))  # no duplicates
        assert set(lst) == brute_moves(geom, grid, clr)


@SETTINGS
@given(polygons(), grids(), clearances, st.floats(0.05, 0.6).map(lambda v: round(v, 4)))
def test_moves_near_octagon_ends_brute(geom, grid, clr, h):
    """With octagon=h a 45-degree move is also near when an end octagon is at < clr - h."""
    want = brute_moves(geom, grid, clr)
    for r in range(grid.rows):
        for c in range(grid.cols):
            for k in (1, 3, 5, 7):
                er, ec = r + DIRS[k][0], c + DIRS[k][1]
                if 0 <= er < grid.rows and 0 <= ec < grid.cols and min(
                        geom.distance(octagon(*xy(grid, r, c), h)),
                        geom.distance(octagon(*xy(grid, er, ec), h))) < clr - h - TOL:
                    want.add((r, c, k))
    for fast in (True, False):
        got = moves_near(geom, grid, clr, fast=fast, octagon=h)
        assert set(zip(*(a.tolist() for a in got))) == want


def test_octagon_end_bans_a_diagonal_the_round_end_allows():
    """A corner 0.61 from a node at 202.5 degrees: the round end (r 0.2) keeps 0.41 >= s 0.4,
    the octagon's corner (0.2165 out) only 0.3935: the 45-degree move from that node is
    banned, the axis-aligned ones are not."""
    import math
    a = math.radians(202.5)
    corner = (0.61 * math.cos(a), 0.61 * math.sin(a))
    ob = box(corner[0] - 1, corner[1] - 1, *corner)  # its upper-right corner at `corner`
    g = GridGeometry(1, 5, 5, 1.0, (-2.0, -2.0))  # node (2, 2) at (0, 0)
    plain = set(zip(*(a.tolist() for a in moves_near(ob, g, 0.6, octagon=0.0))))
    octa = set(zip(*(a.tolist() for a in moves_near(ob, g, 0.6, octagon=0.2))))
    assert (2, 2, 1) not in plain and (2, 2, 1) in octa and (3, 3, 5) in octa  # both directions
    assert (2, 2, 0) not in octa and (2, 2, 2) not in octa


@SETTINGS
@given(polygons(), grids(), halves, clearances)
def test_squares_near_brute(geom, grid, half, clr):
    for fast in (True, False):
        got = as_set(*squares_near(geom, grid, half, clr, fast=fast))
        assert got == brute_squares(geom, grid, half, clr)


def test_empty_geometry_and_far_geometry():
    grid = GridGeometry(1, 5, 5, 1.0, (0.0, 0.0))
    for g in (Polygon(), box(100, 100, 101, 101)):
        assert len(nodes_near(g, grid, 1.0)[0]) == 0
        assert len(moves_near(g, grid, 1.0)[0]) == 0
        assert len(squares_near(g, grid, 0.3, 1.0)[0]) == 0


# ------------------------------------------------------------------------------------
# (b) the rectangle fast path equals the shapely path
# ------------------------------------------------------------------------------------


def _ties_only(a, b, dist, clr):
    """Elements on which two exact methods disagree must be float ties at the threshold."""
    for e in a ^ b:
        assert abs(dist(e) - (clr - TOL)) < 1e-9, (e, dist(e), clr)


@settings(max_examples=200, deadline=None)
@given(rects(), grids(), clearances, halves)
def test_rect_fast_path_equals_shapely(r, grid, clr, half):
    assert rect_of(r) is not None

    def pt(e):
        return Point(*xy(grid, e[0], e[1]))

    def seg(e):
        return LineString([xy(grid, e[0], e[1]),
                           xy(grid, e[0] + DIRS[e[2]][0], e[1] + DIRS[e[2]][1])])

    def sq(e):
        x, y = xy(grid, e[0], e[1])
        return box(x - half, y - half, x + half, y + half) if half > 1e-12 else Point(x, y)

    for fn, args, shape in ((nodes_near, (clr,), pt), (moves_near, (clr,), seg),
                            (squares_near, (half, clr), sq)):
        a = as_set(*fn(r, grid, *args, fast=True))
        b = as_set(*fn(r, grid, *args, fast=False))
        _ties_only(a, b, lambda e: r.distance(shape(e)), clr)


def test_rect_fast_path_equals_shapely_exact_cases():
    # nice numbers: touching exactly at the clearance is legal in both paths
    grid = GridGeometry(1, 8, 8, 1.0, (0.0, 0.0))
    r = box(2.0, 2.0, 3.0, 3.0)
    for clr in (0.5, 1.0, 1.5, 2 ** 0.5, 0.6):
        assert as_set(*nodes_near(r, grid, clr)) == as_set(*nodes_near(r, grid, clr, fast=False))
        assert as_set(*moves_near(r, grid, clr)) == as_set(*moves_near(r, grid, clr, fast=False))
        for half in (0.0, 0.3, 0.5):
            assert (as_set(*squares_near(r, grid, half, clr))
                    == as_set(*squares_near(r, grid, half, clr, fast=False)))
    assert (1, 2) not in as_set(*nodes_near(r, grid, 1.0))  # exactly 1.0 away: legal
    assert (1, 2) in as_set(*nodes_near(r, grid, 1.0 + 2 * TOL))


def test_rect_of():
    assert rect_of(box(0, 0, 2, 1)) == (0, 0, 2, 1)
    assert rect_of(Polygon([(0, 0), (1, 0), (2, 0), (2, 1), (0, 1)])) == (0, 0, 2, 1)
    assert rect_of(shapely.affinity.rotate(box(0, 0, 2, 1), 30)) is None
    assert rect_of(box(0, 0, 2, 2).union(box(2, 0, 3, 1))) is None  # L shape
    assert rect_of(box(0, 0, 4, 4).difference(box(1, 1, 2, 2))) is None  # hole
    assert rect_of(LineString([(0, 0), (1, 0)])) is None


# ------------------------------------------------------------------------------------
# (c) stencils equal brute force on a 9x9 neighbourhood
# ------------------------------------------------------------------------------------

NB = range(-4, 5)


def brute_stencil_nodes(geom, pitch, clr):
    return {(dr, dc) for dr in NB for dc in NB
            if geom.distance(Point(dc * pitch, dr * pitch)) < clr - TOL}


def octagon(x, y, h):
    """The end of a 45-degree DEF wire of half width h as KLayout draws it: flats at h."""
    t = h * (2 ** 0.5 - 1)
    return Polygon([(x + h, y + t), (x + t, y + h), (x - t, y + h), (x - h, y + t),
                    (x - h, y - t), (x - t, y - h), (x + t, y - h), (x + h, y - t)])


def brute_stencil_moves(geom, pitch, clr, half=0.0):
    """Moves near geom: the segment at < clr, or (45-degree moves, `half` > 0) an end octagon
    at < clr - half."""
    out = set()
    for dr in NB:
        for dc in NB:
            for k in range(8):
                a = (dc * pitch, dr * pitch)
                b = ((dc + DIRS[k][1]) * pitch, (dr + DIRS[k][0]) * pitch)
                if geom.distance(LineString([a, b])) < clr - TOL:
                    out.add((dr, dc, k))
                elif half > 0 and k % 2 and min(geom.distance(octagon(*a, half)),
                                                 geom.distance(octagon(*b, half))) < clr - half - TOL:
                    out.add((dr, dc, k))
    return out


def brute_stencil_squares(geom, pitch, half, clr):
    return {(dr, dc) for dr in NB for dc in NB
            if geom.distance(box(dc * pitch - half, dr * pitch - half,
                                 dc * pitch + half, dr * pitch + half)) < clr - TOL}


def tset(a):
    return set(map(tuple, np.asarray(a).tolist()))


@settings(max_examples=25, deadline=None)
@given(st.sampled_from([0.5, 1.0, 1.7]), st.floats(0.05, 0.9), st.floats(0.05, 0.9),
       st.lists(st.floats(0.05, 1.2), min_size=1, max_size=2))
def test_stencils_equal_brute_force(pitch, wf, sf, vf):
    w, s = wf * pitch, sf * pitch
    vias = [v * pitch for v in vf]
    S = Stencils.build(pitch, w, s, vias)
    h = w / 2
    for k in range(8):
        end = (DIRS[k][1] * pitch, DIRS[k][0] * pitch)
        seg = LineString([(0, 0), end])
        nodes = brute_stencil_nodes(seg, pitch, w + s)
        moves = brute_stencil_moves(seg, pitch, w + s, h)
        vs = [brute_stencil_squares(seg, pitch, v / 2, s + w / 2) for v in vias]
        if k % 2:  # a 45-degree piece: its end octagons are copper too
            octs = octagon(0, 0, h).union(octagon(*end, h))
            nodes |= brute_stencil_nodes(octs, pitch, s + h)
            moves |= brute_stencil_moves(octs, pitch, s + h, h)
            vs = [a | brute_stencil_squares(octs, pitch, v / 2, s) for a, v in zip(vs, vias)]
        for lay, ls in enumerate(S.layers):  # uniform rules: every layer has the same wire stencils
            assert tset(ls.seg_nodes[k]) == nodes
            assert tset(ls.seg_moves[k]) == moves
        for j, v in enumerate(vias):  # via j's metal lies on layer j (side 1) and j + 1 (side 0)
            assert tset(S.layers[j].seg_vias[1][k]) == vs[j]
            assert tset(S.layers[j + 1].seg_vias[0][k]) == vs[j]
    pt = Point(0, 0)
    assert tset(S.layers[0].node_nodes) == brute_stencil_nodes(pt, pitch, w + s)
    assert tset(S.layers[0].node_moves) == brute_stencil_moves(pt, pitch, w + s, h)
    for j, v in enumerate(vias):
        assert tset(S.layers[j].node_vias[1]) == brute_stencil_squares(pt, pitch, v / 2, s + w / 2)
        sq = box(-v / 2, -v / 2, v / 2, v / 2)
        for t in (0, 1):  # its metal on the lower and on the upper layer
            ms = S.vias[j][t]
            assert tset(ms.nodes) == brute_stencil_nodes(sq, pitch, s + w / 2)
            assert tset(ms.moves) == brute_stencil_moves(sq, pitch, s + w / 2, h)
            lay = j + t
            for side, j2 in enumerate((lay - 1, lay)):
                want = brute_stencil_squares(sq, pitch, vias[j2] / 2, s) if 0 <= j2 < len(vias) else set()
                assert tset(ms.vias[side]) == want


@pytest.mark.parametrize("pitch, w, s", [(0.1, 0.1, 0.1), (0.05, 0.14, 0.14), (0.07, 0.07, 0.065), (0.2, 0.3, 0.3),
                                          (0.19, 0.46, 0.14), (0.1, 1.6, 1.6), (1.0, 0.4, 0.4), (1.7, 0.3, 1.2)])
def test_turned_segment_stencils_equal_the_computed_ones(pitch, w, s):
    """Moves 2..7 are moves 0 and 1 turned by 90 degrees: the same arrays, bit for bit, as
    computing each of the eight (the pitches and rules of the real designs among them)."""
    turned, direct = raster._segment_stencils(pitch, w, s), raster._segment_stencils(pitch, w, s, True)
    for a, b in zip(turned[0] + turned[1], direct[0] + direct[1]):
        assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)
    assert len(tset(direct[1][3])) == len(tset(direct[1][1])) > 0


def test_stencil_cache_and_symmetry():
    a = Stencils.build(1.0, 0.4, 0.4, [0.6])
    assert Stencils.build(1.0, 0.4, 0.4, (0.6,)) is a
    # a move in seg_moves is listed from both ends
    for k in range(8):
        m = tset(a.layers[0].seg_moves[k])
        for dr, dc, kk in m:
            assert (dr + DIRS[kk][0], dc + DIRS[kk][1], opposite(kk)) in m
        # the routed segment itself and its own nodes are included
        assert (0, 0, k) in m
        assert {(0, 0), tuple(DIRS[k])} <= tset(a.layers[0].seg_nodes[k])


# ------------------------------------------------------------------------------------
# (d) key geometric facts
# ------------------------------------------------------------------------------------


def test_crossing_diagonal_forbidden_adjacent_track_allowed():
    S = Stencils.build(1.0, 0.4, 0.4, []).layers[0]
    m1 = tset(S.seg_moves[1])  # routed (0,0)->(1,1)
    assert (0, 1, 3) in m1 and (1, 0, 7) in m1  # the crossing diagonal, both directions
    m0 = tset(S.seg_moves[0])  # routed (0,0)->(0,1)
    assert (1, 0, 0) not in m0 and (-1, 0, 0) not in m0  # adjacent track at 1.0 > 0.8
    assert (1, 0) not in tset(S.seg_nodes[0])
    assert (1, 0, 7) in m0  # a diagonal ending on the routed segment's node


def test_touching_at_exact_spacing_is_legal():
    S = Stencils.build(1.0, 0.5, 0.5, []).layers[0]  # w + s == 1.0 == pitch
    m0 = tset(S.seg_moves[0])
    assert (1, 0, 0) not in m0 and (-1, 0, 0) not in m0
    assert (1, 0) not in tset(S.seg_nodes[0]) and (1, 1) not in tset(S.seg_nodes[0])
    assert tset(S.node_nodes) == {(0, 0)}
    # the diagonal (0,1)->(1,0) has its midpoint 0.707 from the routed node: too close
    nm = tset(S.node_moves)
    assert (0, 1, 3) in nm and (1, 0, 7) in nm
    # but a diagonal (1,0)->(2,1) is 1.0 away at its nearest point (1,0): allowed
    assert (1, 0, 1) not in nm


def test_inner_corner_of_bend_blocked():
    w = s = 0.4
    S = Stencils.build(1.0, w, s, [])
    shape = (1, 6, 6)
    path = [(0, 2, 1), (0, 2, 2), (0, 3, 3)]  # east then north-east: bend at (2,2)
    halo = path_halo(path, S, shape)
    nodes = set(halo.nodes.tolist())
    inner = 3 * 6 + 2  # node (3,2): 1.0 from the first segment, 0.707 from the second
    assert inner in nodes
    line = LineString([(1, 2), (2, 2), (3, 3)])  # (x=col, y=row)
    assert line.distance(Point(2, 3)) < w + s
    # node (1,3) on the outer side: 1.0 from the first segment, 1.41 from the second
    assert 1 * 6 + 3 not in nodes


# ------------------------------------------------------------------------------------
# path_halo equals a brute force over the real copper of the path
# ------------------------------------------------------------------------------------


@st.composite
def paths(draw):
    L, R, C = 3, 7, 7
    node = (draw(st.integers(0, L - 1)), draw(st.integers(0, R - 1)), draw(st.integers(0, C - 1)))
    out = [node]
    for _ in range(draw(st.integers(0, 6))):
        l, r, c = out[-1]
        k = draw(st.integers(0, 9))
        if k < 8:
            n = (l, r + DIRS[k][0], c + DIRS[k][1])
        else:
            n = (l + (1 if k == UP else -1), r, c)
        if 0 <= n[0] < L and 0 <= n[1] < R and 0 <= n[2] < C and n not in out:
            out.append(n)
    return out


@settings(max_examples=40, deadline=None)
@given(paths(), st.sampled_from([(0.4, 0.4), (0.5, 0.5), (0.3, 0.6), (0.6, 0.3)]),
       st.sampled_from([(0.6, 0.8), (0.2, 0.5)]))
def test_path_halo_brute_force(path, ws, vias):
    w, s = ws
    shape = (3, 7, 7)
    grid = GridGeometry(*shape, 1.0, (0.0, 0.0))
    S = Stencils.build(1.0, w, s, list(vias))
    halo = path_halo(path, S, shape)
    L, R, C = shape
    got_nodes = {np.unravel_index(i, shape) for i in halo.nodes.tolist()}
    got_nodes = {tuple(int(x) for x in t) for t in got_nodes}
    got_moves = {tuple(int(x) for x in np.unravel_index(i, shape)) + (int(k),)
                 for i, k in zip(halo.move_index.tolist(), halo.move_k.tolist())}
    # copper per layer: centreline pieces and via squares
    cl = {l: [] for l in range(L)}
    sq = {l: [] for l in range(L)}
    for a, b in zip(path, path[1:]):
        if a[0] == b[0]:
            cl[a[0]].append(LineString([(a[2], a[1]), (b[2], b[1])]))
        else:
            lo = min(a[0], b[0])
            h = vias[lo] / 2
            for l in (lo, lo + 1):
                sq[l].append(box(a[2] - h, a[1] - h, a[2] + h, a[1] + h))
    for n in path:
        cl[n[0]].append(Point(n[2], n[1]))
    exp_nodes, exp_moves = set(), set()
    for l in range(L):
        centre = shapely.union_all(cl[l]) if cl[l] else None
        squares = shapely.union_all(sq[l]) if sq[l] else None
        for g, clr_wire, clr_via in ((centre, w + s, s + w / 2), (squares, s + w / 2, s)):
            if g is None:
                continue
            exp_nodes |= {(l, r, c) for r, c in brute_nodes(g, grid, clr_wire)}
            exp_moves |= {(l, r, c, k) for r, c, k in brute_moves(g, grid, clr_wire)}
            for i in (l - 1, l):
                if 0 <= i < L - 1:
                    for r, c in brute_squares(g, grid, vias[i] / 2, clr_via):
                        exp_moves |= {(i, r, c, UP), (i + 1, r, c, DOWN)}
    assert got_nodes == exp_nodes
    assert got_moves == exp_moves


@pytest.mark.nojit
@settings(max_examples=60, deadline=None)
@given(paths(), st.sampled_from([(0.4, 0.4), (0.5, 0.5), (0.3, 0.6), (0.6, 0.3)]),
       st.sampled_from([(0.6, 0.8), (0.2, 0.5)]))
def test_stamp_path_equals_path_halo(path, ws, vias):
    """The router's in-place Numba stamping blocks exactly what path_halo lists."""
    from era_route.halo import stamp_path

    shape = (3, 7, 7)
    S = Stencils.build(1.0, *ws, list(vias))
    halo = path_halo(path, S, shape)
    want_b = np.zeros(shape, dtype=bool)
    want_b.reshape(-1)[halo.nodes] = True
    want_f = np.zeros(shape, dtype=np.uint16)
    np.bitwise_or.at(want_f.reshape(-1), halo.move_index, (1 << halo.move_k).astype(np.uint16))
    # the second pair of arrays is a strided view, as the searcher's padded grid is
    b, f = np.zeros(shape, dtype=bool), np.zeros(shape, dtype=np.uint16)
    pb, pf = np.zeros((3, 9, 9), dtype=bool), np.zeros((3, 9, 9), dtype=np.uint16)
    stamp_path(np.array(path), S, b, f, pb[:, 1:-1, 1:-1], pf[:, 1:-1, 1:-1])
    assert np.array_equal(b, want_b) and np.array_equal(f, want_f)
    assert np.array_equal(pb[:, 1:-1, 1:-1], want_b) and np.array_equal(pf[:, 1:-1, 1:-1], want_f)
    assert not pb[:, 0].any() and not pb[:, -1].any() and not pb[:, :, 0].any() and not pb[:, :, -1].any()


def test_apply_offsets_clip():
    offs = np.array([[0, 0], [0, 1], [-1, 0], [5, 5]])
    flat = apply_offsets([0, 0], [0, 2], offs, (3, 3))
    assert sorted(flat.tolist()) == [0, 1, 2]
    f, k = apply_move_offsets([0], [2], np.array([[0, 0, 0], [0, 0, 4], [0, 0, 2], [1, 0, 1]]),
                              (3, 3))
    assert sorted(zip(f.tolist(), k.tolist())) == [(2, 2), (2, 4)]


def test_path_halo_rejects_jumps():
    S = Stencils.build(1.0, 0.4, 0.4, [0.6])
    with pytest.raises(ValueError):
        path_halo([(0, 0, 0), (0, 0, 2)], S, (2, 4, 4))


# ------------------------------------------------------------------------------------
# (e) die edge and (f) rasterise a tiny design
# ------------------------------------------------------------------------------------

LAYERS = (Layer("M1", (1, 0)), Layer("M2", (2, 0)))
VIAS = (ViaDef("V1", (3, 0), 0.6, "M1", "M2"),)


def design(obstacles=(), die=(0.0, 0.0, 10.0, 10.0), origin=(0.0, 0.0), w=0.4, s=0.4):
    return Design("t", "um", die, GridSpec(1.0, origin), Rules(w, s, 1.0), LAYERS, VIAS,
                  tuple(obstacles), ())


def test_die_edge_blocking():
    d = design(origin=(0.2, 0.2))  # nodes at 0.2 .. 9.2: first column exactly w/2 inside
    g = GridGeometry.of(d)
    r = rasterise(d)
    assert g.shape == (2, 10, 10)
    assert not r.blocked[:, :, 0].any() and not r.blocked[:, 0, :].any()  # touching: legal
    assert not r.blocked.any()
    # via square (half 0.3) at x = 0.2 leaves the die: forbidden, on both layers
    assert (r.forbidden[0, 5, 0] & (1 << UP)) and (r.forbidden[1, 5, 0] & (1 << DOWN))
    assert not (r.forbidden[0, 5, 1] & (1 << UP))
    assert not (r.forbidden[1, 5, 1] & (1 << DOWN))
    assert not (r.forbidden[:, :, :] & 0xFF).any()  # no planar move bits from the die

    d = design(origin=(0.0, 0.0))  # nodes on the die boundary
    r = rasterise(d)
    assert r.blocked[:, :, 0].all() and r.blocked[:, 0, :].all() and r.blocked[:, -1, :].all()
    assert not r.blocked[:, 1:-1, 1:-1].any()

    d = design(origin=(-1.0, -1.0))  # nodes outside the die
    r = rasterise(d)
    assert r.blocked[:, :, 0].all() and r.blocked[:, :, 1].all() and not r.blocked[:, 2, 2].any()


def test_rasterise_tiny_design():
    ob1 = Obstacle(box(3.0, 3.0, 4.0, 4.0), "M1", "obstacles[0]")
    ob2 = Obstacle(Polygon([(7, 2), (8, 3), (7, 4), (6, 3)]), None, "obstacles[1]")
    d = design([ob1, ob2], origin=(0.5, 0.5))
    g = GridGeometry.of(d)
    r = rasterise(d)
    assert r.blocked.shape == r.forbidden.shape == g.shape
    assert r.forbidden.dtype == np.uint16 and r.blocked.dtype == bool
    w, s = 0.4, 0.4
    clr = s + w / 2
    n1 = brute_nodes(ob1.polygon, g, clr)
    n2 = brute_nodes(ob2.polygon, g, clr)
    assert set(zip(*np.nonzero(r.blocked[0]))) == n1 | n2
    assert set(zip(*np.nonzero(r.blocked[1]))) == n2
    m1 = brute_moves(ob1.polygon, g, clr)
    m2 = brute_moves(ob2.polygon, g, clr)
    for lay, moves in ((0, m1 | m2), (1, m2)):
        got = {(rr, cc, k) for rr in range(g.rows) for cc in range(g.cols) for k in range(8)
               if r.forbidden[lay, rr, cc] >> k & 1}
        assert got == moves
    # vias: too close to an obstacle on either layer -> UP on M1 and DOWN on M2
    v = brute_squares(ob1.polygon, g, 0.3, s) | brute_squares(ob2.polygon, g, 0.3, s)
    up = {(rr, cc) for rr in range(g.rows) for cc in range(g.cols) if r.forbidden[0, rr, cc] >> UP & 1}
    down = {(rr, cc) for rr in range(g.rows) for cc in range(g.cols)
            if r.forbidden[1, rr, cc] >> DOWN & 1}
    assert up == down == v
    assert (3, 3) in v  # node (3,3) at (3.5, 3.5) is inside ob1
    # no via off the layer stack
    assert (r.forbidden[1] >> UP & 1).all() and (r.forbidden[0] >> DOWN & 1).all()
    # node (2,2) at (2.5, 2.5) is 0.707 >= 0.6 from ob1's corner: clear, but the diagonal
    # (2,2)->(3,3) runs into ob1
    assert not r.blocked[0, 2, 2] and r.forbidden[0, 2, 2] >> 1 & 1


def test_diagonal_past_corner_forbidden_with_clear_ends():
    # a small obstacle on the midpoint (1.5, 0.5) of the diagonal (r0,c1)->(r1,c2): both
    # end nodes are 0.636 away (clear at 0.45) but the segment runs through it
    grid = GridGeometry(1, 4, 4, 1.0, (0.0, 0.0))
    ob = box(1.45, 0.45, 1.55, 0.55)
    clr = 0.45
    nodes = as_set(*nodes_near(ob, grid, clr))
    moves = as_set(*moves_near(ob, grid, clr))
    assert (0, 1) not in nodes and (1, 2) not in nodes
    assert (0, 1, 1) in moves and (1, 2, 5) in moves


def test_stamp_path_rejects_what_path_halo_rejects():
    from era_route.halo import stamp_path

    S = Stencils.build(1.0, 0.4, 0.4, [0.4])
    z = (np.zeros((3, 4, 4), dtype=bool), np.zeros((3, 4, 4), dtype=np.uint16))
    with pytest.raises(ValueError, match="not a move"):
        stamp_path(np.array([(0, 0, 0), (0, 0, 2)]), S, *z, *z)
    with pytest.raises(ValueError, match="no via|the stencils have"):
        stamp_path(np.array([(1, 1, 1), (2, 1, 1)]), S, *z, *z)
    assert not z[0].any() and not z[1].any()


# ------------------------------------------------------------------------------------
# (g) rasterise against brute force: repeated shapes (the per-shape cache of `near`),
#     holes, shapes past the die or far outside it, per-layer direction rules
# ------------------------------------------------------------------------------------

_SHAPES = [box(0.0, 0.0, 1.5, 0.8), Polygon([(0, 0), (2.0, 0), (0, 2.0)]),
           Polygon([(0, 0), (3, 0), (3, 3), (0, 3)], [[(1, 1), (2, 1), (2, 2), (1, 2)]]),
           Polygon([(0, 0), (1.3, 0.2), (0.4, 1.1)])]


@st.composite
def _raster_cases(draw):
    obstacles = []
    for k in range(draw(st.integers(1, 6))):
        shape = draw(st.sampled_from(_SHAPES))
        dx = draw(st.sampled_from([-40.0, -1.0, 0.0, 2.0, 2.5, 3.0, 5.25, 7.0, 9.5]))
        dy = draw(st.sampled_from([-1.0, 0.0, 1.0, 3.0, 4.5, 8.0, 9.0]))
        layer = draw(st.sampled_from([None, "M1", "M2"]))
        obstacles.append(Obstacle(shapely.affinity.translate(shape, dx, dy), layer, f"obstacles[{k}]"))
    dirs = (draw(st.sampled_from(["all", "manhattan", "horizontal", "vertical"])),
            draw(st.sampled_from(["all", "manhattan", "horizontal", "vertical"])))
    return obstacles, dirs


@given(_raster_cases())
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_rasterise_equals_brute_force(case):
    from era_route.raster import direction_bits

    obstacles, dirs = case
    layers = tuple(Layer(n, g, directions=d) for (n, g), d in zip([("M1", (1, 0)), ("M2", (2, 0))], dirs))
    d = Design("t", "um", (0.0, 0.0, 10.0, 10.0), GridSpec(1.0, (0.5, 0.5)), Rules(0.4, 0.4, 1.0),
               layers, VIAS, tuple(obstacles), ())
    g = GridGeometry.of(d)
    r = rasterise(d)
    clr = 0.4 + 0.2
    for lay, name in enumerate(("M1", "M2")):
        mine = [ob.polygon for ob in obstacles if ob.layer in (None, name)]
        nodes = set().union(*(brute_nodes(p, g, clr) for p in mine))
        assert set(zip(*np.nonzero(r.blocked[lay]))) == nodes
        moves = set().union(*(brute_moves(p, g, clr) for p in mine))
        bits = direction_bits(dirs[lay])
        moves |= {(rr, cc, k) for rr in range(g.rows) for cc in range(g.cols) for k in range(8) if bits >> k & 1}
        got = {(rr, cc, k) for rr in range(g.rows) for cc in range(g.cols) for k in range(8)
               if r.forbidden[lay, rr, cc] >> k & 1}
        assert got == moves
    vias = set().union(*(brute_squares(ob.polygon, g, 0.3, 0.4) for ob in obstacles))
    up = {(rr, cc) for rr in range(g.rows) for cc in range(g.cols) if r.forbidden[0, rr, cc] >> UP & 1}
    assert up == vias
