"""The batched rectangle path (era_route/rectk.py, `raster.near_rects`) against the exact
per-shape path (`raster.near`, `rasterise(fast=False)`, `pin_reservation(fast=False)`) and
against brute force: random rectangles, grids, clearances, octagon ends, off-centre via
sites, spacing tables by width, shapes past the die, shapes large enough to be tiled."""

from __future__ import annotations


import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings, strategies as st
from shapely.geometry import LineString, Point, Polygon, box

from era_route.grid import DIRS, UP, DOWN, GridGeometry
from era_route.model import Design, EndOfLine, GridSpec, Layer, Net, Obstacle, Pin, Rules, SpacingTable, ViaDef
from era_route.pins import PinSite, pin_reservation, pin_reservations
from era_route.raster import (TOL, local_items, near, near_rects, rasterise, rect_mask, rect_of,
                              tile_items)
from test_raster import brute_moves, brute_nodes, grids, octagon, rects, xy

SETTINGS = settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# site rectangles relative to the node: centred, off-centre, a point
SITES = [(-0.2, -0.15, 0.3, 0.15), (-0.25, -0.3, 0.35, 0.25), (-0.1, -0.1, 0.1, 0.1), (0.0, 0.0, 0.0, 0.0)]
clearances = st.floats(0.05, 2.0).map(lambda v: round(v, 4))
halves = st.sampled_from([0.0, 0.1, 0.2, 0.35])


def _sets(nodes, moves, sites):
    """(nodes, moves in both directions, sites) of near_rects' output as sets."""
    n = {tuple(r) for r in nodes[:, 2:].tolist()}
    m = set()
    for _, _, r, c, k in moves.tolist():
        m.add((r, c, k))
        m.add((r + int(DIRS[k, 0]), c + int(DIRS[k, 1]), k + 4))
    s = {tuple(r) for r in sites[:, 1:].tolist()}
    return n, m, s


def _near_sets(geoms, grid, clr, sites, half):
    n, m, s = set(), set(), set()
    for g in geoms:
        got = near(g, grid, clr, [(r, c) for _, r, c in sites], cache={}, octagon=half)
        n |= set(zip(*(a.tolist() for a in got.nodes)))
        m |= set(zip(*(a.tolist() for a in got.moves)))
        for (j, _, _), (rr, cc) in zip(sites, got.squares):
            s |= {(j, r, c) for r, c in zip(rr.tolist(), cc.tolist())}
    return n, m, s


@SETTINGS
@given(st.lists(rects(), min_size=1, max_size=4), grids(), clearances, halves,
       st.lists(st.tuples(st.sampled_from(SITES), clearances), max_size=2))
def test_near_rects_equals_near(rs, grid, clr, half, site_rules):
    """Same frames, same arithmetic: exactly `near`'s nodes, moves and via sites; and the
    in-place form sets exactly those bits."""
    sites = [(j, r, c) for j, (r, c) in enumerate(site_rules)]
    items = local_items(np.array([r.bounds for r in rs]), np.zeros(len(rs), np.int64), grid)
    got = _sets(*near_rects(items, grid, clr, sites, octagon=half))
    assert got == _near_sets(rs, grid, clr, sites, half)

    out = (np.zeros((1, grid.rows, grid.cols), bool), np.zeros((1, grid.rows, grid.cols), np.uint16),
           np.zeros((max(len(sites), 1), grid.rows, grid.cols), bool))
    near_rects(items, grid, clr, sites, octagon=half, out=out)
    assert {(r, c) for r, c in zip(*np.nonzero(out[0][0]))} == got[0]
    assert {(r, c, k) for r, c in zip(*np.nonzero(out[1][0])) for k in range(8)
            if out[1][0, r, c] >> k & 1} == got[1]
    assert {(j, r, c) for j, r, c in zip(*np.nonzero(out[2]))} == got[2]


def _ties_only(diff, dist, thr):
    for e in diff:
        assert abs(dist(e) - thr) < 1e-9, (e, dist(e), thr)


@SETTINGS
@given(rects(), grids(), clearances, halves, st.sampled_from(SITES), clearances)
def test_near_rects_brute_force(r, grid, clr, half, site, sclr):
    """Against one GEOS distance per node, move, octagon and via site of the whole grid
    (differences only at float ties on the threshold)."""
    items = local_items(np.array([r.bounds]), np.zeros(1, np.int64), grid)
    nodes, moves, sites = _sets(*near_rects(items, grid, clr, [(0, site, sclr)], octagon=half))

    _ties_only(nodes ^ brute_nodes(r, grid, clr), lambda e: r.distance(Point(*xy(grid, *e))), clr - TOL)
    want = brute_moves(r, grid, clr)
    if half > 0:
        for rr in range(grid.rows):
            for cc in range(grid.cols):
                for k in (1, 3, 5, 7):
                    er, ec = rr + DIRS[k][0], cc + DIRS[k][1]
                    if 0 <= er < grid.rows and 0 <= ec < grid.cols and min(
                            r.distance(octagon(*xy(grid, rr, cc), half)),
                            r.distance(octagon(*xy(grid, er, ec), half))) < clr - half - TOL:
                        want.add((rr, cc, k))

    def seg(e):
        a = xy(grid, e[0], e[1])
        return r.distance(LineString([a, xy(grid, e[0] + DIRS[e[2]][0], e[1] + DIRS[e[2]][1])]))

    def oct_dist(e):
        a, b = xy(grid, e[0], e[1]), xy(grid, e[0] + DIRS[e[2]][0], e[1] + DIRS[e[2]][1])
        return min(r.distance(octagon(*a, half)), r.distance(octagon(*b, half)))

    for e in moves ^ want:  # only float ties on one of the two thresholds
        assert abs(seg(e) - (clr - TOL)) < 1e-9 or \
            (half > 0 and e[2] % 2 and abs(oct_dist(e) - (clr - half - TOL)) < 1e-9), e

    def site_shape(e):
        x, y = xy(grid, e[1], e[2])
        if site[2] - site[0] > 0:
            return box(x + site[0], y + site[1], x + site[2], y + site[3])
        return Point(x + site[0], y + site[1])

    want_s = {(0, rr, cc) for rr in range(grid.rows) for cc in range(grid.cols)
              if r.distance(site_shape((0, rr, cc))) < sclr - TOL}
    _ties_only(sites ^ want_s, lambda e: r.distance(site_shape(e)), sclr - TOL)


def test_lt_is_hypot_exactly():
    """The squared pre-test of rectk._lt never changes hypot's verdict, also at ties."""
    from era_route.rectk import _lt

    rng = np.random.default_rng(0)
    a, b = rng.uniform(0, 3, 4000), rng.uniform(0, 3, 4000)
    h = np.hypot(a, b)
    for t in np.concatenate([h, np.nextafter(h, 0), np.nextafter(h, 9), h * (1 + 1e-10), h * (1 - 1e-10),
                             rng.uniform(0, 4, 4000)]).reshape(-1, len(a)):
        assert [_lt(x, y, z) for x, y, z in zip(a, b, t)] == (np.hypot(a, b) < t).tolist()
    assert not _lt(0.0, 0.0, 0.0) and not _lt(1.0, 0.0, -1.0)


def test_rect_mask_equals_rect_of():
    geoms = [box(0, 0, 2, 1), Polygon([(0, 0), (1, 0), (2, 0), (2, 1), (0, 1)]),
             shapely.affinity.rotate(box(0, 0, 2, 1), 30), box(0, 0, 2, 2).union(box(2, 0, 3, 1)),
             box(0, 0, 4, 4).difference(box(1, 1, 2, 2)), LineString([(0, 0), (1, 0)]), Point(1, 1),
             Polygon([(0, 0), (2, 0), (0, 2)]), box(5, 5, 5, 6), Polygon()]
    assert rect_mask(geoms).tolist() == [rect_of(g) is not None for g in geoms]
    assert rect_mask([]).tolist() == []


# ------------------------------------------------------------------------------------
# whole designs: rasterise(fast=True) == rasterise(fast=False), bit for bit
# ------------------------------------------------------------------------------------

TABLE = SpacingTable((0.0,), (0.0, 0.6, 1.5), ((0.25,), (0.4,), (0.7,)))
RULES3 = [(0.2, 0.25), (0.35, 0.3), (0.5, 0.4)]
VIAS3 = [((-0.2, -0.15, 0.3, 0.15), (-0.2, -0.3, 0.2, 0.45), (-0.1, -0.1, 0.1, 0.1), 0.9),
         ((-0.25, -0.3, 0.35, 0.25), (-0.3, -0.25, 0.4, 0.3), (-0.15, -0.1, 0.15, 0.1), 0.0)]


def design3(obstacles=(), nets=(), size=40, pitch=0.5, origin=(0.13, 0.07), table=True, eol=False) -> Design:
    layers = tuple(Layer(f"M{i + 1}", (10 * (i + 1), 0), width=w, spacing=s,
                         spacing_table=TABLE if table and i < 2 else None, directions=d,
                         end_of_line=EndOfLine(s + 0.1, w + 0.35, 0.05 * i) if eol else None)
                   for i, ((w, s), d) in enumerate(zip(RULES3, ["all", "manhattan", "all"])))
    vdefs = tuple(ViaDef(f"V{j + 1}", (10 * (j + 1) + 5, 0), 1.0, f"M{j + 1}", f"M{j + 2}",
                         bottom=b, top=t, cut=c, cut_spacing=cs) for j, (b, t, c, cs) in enumerate(VIAS3))
    die = (0.0, 0.0, size * pitch, size * pitch * 0.8)
    return Design("r", "um", die, GridSpec(pitch, origin), Rules(0.3, 0.3, 1.0), layers, vdefs,
                  tuple(obstacles), tuple(nets))


coord = st.integers(-20, 230).map(lambda i: i / 10.0)
side = st.one_of(st.integers(1, 30).map(lambda i: i / 10.0), st.floats(0.05, 4.0).map(lambda v: round(v, 5)))


@st.composite
def obstacle_sets(draw):
    obs = []
    for k in range(draw(st.integers(1, 12))):
        x, y = draw(coord), draw(coord)
        if draw(st.integers(0, 9)) == 0:  # long: a rail, tiled
            geom = box(x - 5, y, x + 25, y + draw(side))
        elif draw(st.integers(0, 9)) == 0:  # not a rectangle: the per-shape path beside the batch
            geom = Polygon([(x, y), (x + 2, y), (x, y + 1.5)])
        else:
            geom = box(x, y, x + draw(side), y + draw(side))
        obs.append(Obstacle(geom, draw(st.sampled_from([None, "M1", "M2", "M3"])), f"obstacles[{k}]"))
    return obs


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(obstacle_sets(), st.sampled_from([0.5, 0.37]), st.booleans())
def test_rasterise_fast_equals_per_shape(obs, pitch, cache):
    d = design3(obs, pitch=pitch)
    a = rasterise(d, cache=cache)
    b = rasterise(d, cache=cache, fast=False)
    assert np.array_equal(a.blocked, b.blocked)
    assert np.array_equal(a.forbidden, b.forbidden)


def test_rasterise_fast_equals_per_shape_exact_touches():
    """Obstacles at exactly the clearance from rows of nodes (nice numbers), copies of one
    cell at many offsets, a spacing table row change at exactly its width."""
    obs = []
    for i in range(6):
        for j in range(5):
            x, y = 1.0 + 3.1 * i, 1.0 + 2.3 * j
            obs.append(Obstacle(box(x, y, x + 0.6, y + 0.5), ["M1", "M2", "M3"][(i + j) % 3], f"o{i}{j}"))
            obs.append(Obstacle(box(x + 1.0, y, x + 1.5, y + 1.5), None, f"w{i}{j}"))
    d = design3(obs, pitch=0.5, origin=(0.0, 0.0))
    a, b = rasterise(d), rasterise(d, fast=False)
    assert np.array_equal(a.blocked, b.blocked) and np.array_equal(a.forbidden, b.forbidden)
    assert a.blocked[0].any() and (a.forbidden[0] & (1 << UP)).any()


# ------------------------------------------------------------------------------------
# pin reservations
# ------------------------------------------------------------------------------------

@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(coord, coord, side, side, st.sampled_from(["M1", "M2", "M3"]), st.booleans()),
                min_size=1, max_size=6), st.booleans())
def test_pin_reservation_fast_equals_near(specs, eol):
    """The batched rectangles (and, with end-of-line rules, the batched fronts) reserve
    exactly what the per-shape path does."""
    pins = []
    for k, (x, y, w, h, layer, multi) in enumerate(specs):
        rect = (x, y, x + w, y + h)
        shapes = ((layer, rect), ("M1", (x, y, x + 0.3, y + 2.0))) if multi else ()
        pins.append(Pin(layer, rect=rect, path=f"p{k}", shapes=shapes))
    pins.append(Pin("M2", at=(5.0, 5.0), path="pt"))  # a point: the per-shape path
    stub = PinSite(Pin("M1", rect=(7.0, 7.0, 7.1, 7.1), path="st"), 0, np.zeros((0, 3), np.int64),
                   ((7.05, 7.05), (7.05, 7.5), (7.5, 7.5)))  # a rect with a stub: both paths
    # a narrow pin inside another net's wide one: its fronts reach into that pin's interior
    big, narrow = Pin("M1", rect=(10.0, 10.0, 13.0, 13.0), path="big"), Pin("M1", rect=(11.0, 11.0, 11.2, 11.8), path="nw")
    nets = [pins[0::2] + [big], pins[1::2] + [narrow]]
    d = design3(nets=tuple(Net(f"n{i}", tuple(p)) for i, p in enumerate(nets) if p), eol=eol)
    grid = GridGeometry.of(d)
    sites = [[PinSite(p, d.layer_index(p.layer), np.zeros((0, 3), np.int64), None) for p in ps] for ps in nets]
    sites[0].append(stub)
    def same(a, b):
        assert np.array_equal(a[0], b[0])
        assert set(zip(a[1].tolist(), a[2].tolist())) == set(zip(b[1].tolist(), b[2].tolist()))

    together = pin_reservations(d, grid, sites)
    for net_sites, a, b in zip(sites, together, pin_reservations(d, grid, sites, fast=False)):
        same(a, b)
        assert set(a[2].tolist()) <= set(range(8)) | {UP, DOWN}
        # one net alone: fast and per-shape agree; it does not see the other net's pins, whose
        # interiors exempt nodes from its fronts, so it equals the joint one without fronts
        c = pin_reservation(d, grid, net_sites)
        same(c, pin_reservation(d, grid, net_sites, fast=False))
        if not eol:
            same(a, c)


def test_pin_reservation_of_fronts_into_another_nets_pin():
    """A narrow pin's end-of-line front reaches into another net's wide pin: the nodes there
    are exempt (that net's wire adds no copper in front of the line end), in the batched and
    the per-shape reservation alike; one net alone cannot know it and reserves them."""
    big, narrow = Pin("M1", rect=(10.0, 10.0, 13.0, 13.0), path="big"), Pin("M1", rect=(11.0, 11.0, 11.2, 11.8), path="nw")
    d = design3(nets=(Net("n0", (big,)), Net("n1", (narrow,))), eol=True)
    grid = GridGeometry.of(d)
    sites = [[PinSite(p, 0, np.zeros((0, 3), np.int64), None)] for p in (big, narrow)]
    fast, slow = pin_reservations(d, grid, sites), pin_reservations(d, grid, sites, fast=False)
    for a, b in zip(fast, slow):
        assert np.array_equal(a[0], b[0])
        assert set(zip(a[1].tolist(), a[2].tolist())) == set(zip(b[1].tolist(), b[2].tolist()))
    lone = pin_reservation(d, grid, sites[1])
    assert len(np.setdiff1d(lone[0], fast[1][0])) > 0 and not len(np.setdiff1d(fast[1][0], lone[0]))


# ------------------------------------------------------------------------------------
# the kernel as plain Python (NUMBA_DISABLE_JIT=1 pytest -m nojit)
# ------------------------------------------------------------------------------------

@pytest.mark.nojit
def test_near_rects_small_cases():
    grid = GridGeometry(1, 9, 8, 0.5, (0.1, -0.2))
    rs = [box(0.3, 0.4, 1.2, 0.9), box(2.0, 1.0, 2.05, 3.5), box(-1.0, 2.5, 0.6, 2.9)]
    sites = [(0, SITES[0], 0.3), (1, SITES[3], 0.45)]
    for clr, half in ((0.45, 0.0), (0.45, 0.2), (0.7, 0.35)):
        items = local_items(np.array([r.bounds for r in rs]), np.zeros(len(rs), np.int64), grid)
        assert _sets(*near_rects(items, grid, clr, sites, octagon=half)) == _near_sets(rs, grid, clr, sites, half)
        tiles = tile_items(np.array([r.bounds for r in rs]), np.zeros(len(rs), np.int64), np.full(len(rs), 2.0), grid)
        got = _sets(*near_rects(tiles, grid, clr, sites, octagon=half))
        assert got == _near_sets(rs, grid, clr, sites, half)
