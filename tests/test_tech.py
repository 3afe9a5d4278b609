"""Per-layer technology: the rules every stage reads (era_route.tech), and the rasteriser's
and stencils' use of them, against brute force over the real copper."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from shapely.geometry import LineString, Point, Polygon, box

from era_route.design import load_design
from era_route.errors import DesignError
from era_route.grid import DIRS, DOWN, UP, GridGeometry
from era_route.halo import stamp_path
from era_route.model import Design, GridSpec, Layer, Obstacle, Rules, SpacingTable, ViaDef
from era_route.raster import TOL, Stencils, path_halo, rasterise
from era_route.tech import Tech
from test_raster import paths  # random contiguous 3-layer paths on 7x7

SQ2 = math.sqrt(2.0)


def octagon(x, y, h):
    """The end of a 45-degree DEF wire of half width h as KLayout draws it: flats at h."""
    t = h * (SQ2 - 1)
    return Polygon([(x + h, y + t), (x + t, y + h), (x - t, y + h), (x - h, y + t),
                    (x - h, y - t), (x - t, y - h), (x + t, y - h), (x + h, y - t)])


def shifted(r, x, y):
    return box(r[0] + x, r[1] + y, r[2] + x, r[3] + y)


# three layers of different rules; rectangular, off-centre vias (metal and cuts)
RULES = [(0.2, 0.25), (0.35, 0.3), (0.5, 0.4)]
VIAS = [((-0.2, -0.15, 0.3, 0.15), (-0.2, -0.3, 0.2, 0.45), (-0.1, -0.1, 0.1, 0.1), 0.9),
        ((-0.25, -0.3, 0.35, 0.25), (-0.3, -0.25, 0.4, 0.3), (-0.15, -0.1, 0.15, 0.1), 0.0)]


def tech_design(obstacles=(), rules=RULES, vias=VIAS, table=None, shape=(3, 7, 7)) -> Design:
    L, R, C = shape
    layers = tuple(Layer(f"M{i + 1}", (10 * (i + 1), 0), width=w, spacing=s,
                         spacing_table=table if i == 0 else None) for i, (w, s) in enumerate(rules[:L]))
    vdefs = tuple(ViaDef(f"V{j + 1}", (10 * (j + 1) + 5, 0), 1.0, f"M{j + 1}", f"M{j + 2}",
                         bottom=b, top=t, cut=c, cut_spacing=cs) for j, (b, t, c, cs) in enumerate(vias[:L - 1]))
    return Design("t", "um", (-0.5, -0.5, C - 0.5, R - 0.5), GridSpec(1.0, (0.0, 0.0)), Rules(0.3, 0.3, 1.0),
                  layers, vdefs, tuple(obstacles), ())


def test_tech_resolves_layers_and_vias():
    d = tech_design()
    t = Tech.of(d)
    assert Tech.of(d) is t  # cached on the design
    assert [(ly.width, ly.spacing) for ly in t.layers] == RULES
    assert t.via(0).bottom == VIAS[0][0] and t.via(0).top == VIAS[0][1] and t.via(0).cut == VIAS[0][2]
    assert t.via(0).metal(0) == VIAS[0][0] and t.via(0).metal(1) == VIAS[0][1]
    assert t.via(2) is None and t.via(-1) is None
    assert [j for j, _ in t.vias_on(1)] == [0, 1]
    assert t.clear_centre(1) == pytest.approx(0.3 + 0.35 / 2)
    assert t.centre_to_centre(2) == pytest.approx(0.9)
    # defaults: a layer without its own rules takes `rules`; a via without rects is its square
    plain = Design("p", "um", (0, 0, 5, 5), GridSpec(1.0, (0.5, 0.5)), Rules(0.4, 0.2, 1.0),
                   (Layer("A", (1, 0)), Layer("B", (2, 0))), (ViaDef("V", (3, 0), 0.6, "A", "B"),), (), ())
    pt = Tech.of(plain)
    assert (pt.width(0), pt.spacing(1)) == (0.4, 0.2)
    assert pt.via(0).bottom == pt.via(0).top == pt.via(0).cut == (-0.3, -0.3, 0.3, 0.3)


def test_spacing_table():
    table = SpacingTable((0.0, 1.0), (0.0, 0.5, 1.5), ((0.1, 0.12), (0.2, 0.25), (0.4, 0.5)))
    assert table.spacing(0.1, 0.0) == 0.1
    assert table.spacing(0.5, 0.5) == 0.2
    assert table.spacing(0.6) == 0.25  # the longest run by default
    assert table.spacing(2.0, 3.0) == 0.5
    d = tech_design(table=table)
    t = Tech.of(d)
    # M1's routed spacing follows the widest copper it draws: its 0.3-wide via metal -> row 0
    assert t.spacing(0) == 0.25  # the layer's own spacing is larger than the table's 0.12
    assert t.spacing(0, 1.6) == 0.5  # a wide shape needs the table's wide-row spacing


# ------------------------------------------------------------------------------------
# path_halo / stamp_path against brute force over the path's real copper
# ------------------------------------------------------------------------------------


def brute_halo(path, d: Design, shape):
    """What the path's copper blocks, from the rules of each layer, one shapely distance per
    node, move and via site of the whole grid."""
    t = Tech.of(d)
    L, R, C = shape
    centre = {lay: [] for lay in range(L)}  # wire centrelines (radius w/2)
    poly = {lay: [] for lay in range(L)}  # copper polygons: via metal, 45-degree end octagons
    cuts = {j: [] for j in range(L - 1)}
    for a, b in zip(path, path[1:]):
        if a[0] == b[0]:
            centre[a[0]].append(LineString([(a[2], a[1]), (b[2], b[1])]))
            if a[1] != b[1] and a[2] != b[2]:
                h = t.layers[a[0]].half
                poly[a[0]] += [octagon(a[2], a[1], h), octagon(b[2], b[1], h)]
        else:
            j = min(a[0], b[0])
            v = t.via(j)
            poly[j].append(shifted(v.bottom, a[2], a[1]))
            poly[j + 1].append(shifted(v.top, a[2], a[1]))
            cuts[j].append(shifted(v.cut, a[2], a[1]))
    for n in path:
        centre[n[0]].append(Point(n[2], n[1]))
    nodes, moves = set(), set()

    def near_move(g, clr, half, r, c, k):
        a = (c, r)
        b = (c + DIRS[k][1], r + DIRS[k][0])
        if g.distance(LineString([a, b])) < clr - TOL:
            return True
        return k % 2 == 1 and min(g.distance(octagon(*a, half)), g.distance(octagon(*b, half))) < clr - half - TOL

    for lay in range(L):
        ly = t.layers[lay]
        w, s, h = ly.width, ly.spacing, ly.half
        cl = shapely.union_all(centre[lay]) if centre[lay] else None
        pg = shapely.union_all(poly[lay]) if poly[lay] else None
        for g, clr_wire, clr_metal in ((cl, w + s, s + h), (pg, s + h, s)):
            if g is None:
                continue
            for r in range(R):
                for c in range(C):
                    if g.distance(Point(c, r)) < clr_wire - TOL:
                        nodes.add((lay, r, c))
                    for k in range(8):
                        er, ec = r + DIRS[k][0], c + DIRS[k][1]
                        if 0 <= er < R and 0 <= ec < C and near_move(g, clr_wire, h, r, c, k):
                            moves.add((lay, r, c, k))
                    for j, v in t.vias_on(lay):
                        if j < L - 1 and g.distance(shifted(v.metal(lay), c, r)) < clr_metal - TOL:
                            moves |= {(j, r, c, UP), (j + 1, r, c, DOWN)}
    for j, cs in cuts.items():
        v = t.via(j)
        if cs and v.cut_spacing > 0:
            g = shapely.union_all(cs)
            for r in range(R):
                for c in range(C):
                    if g.distance(shifted(v.cut, c, r)) < v.cut_spacing - TOL:
                        moves |= {(j, r, c, UP), (j + 1, r, c, DOWN)}
    return nodes, moves


@settings(max_examples=40, deadline=None)
@given(paths())
def test_path_halo_per_layer_brute_force(path):
    shape = (3, 7, 7)
    d = tech_design()
    S = Stencils.of(Tech.of(d), 1.0)
    halo = path_halo(path, S, shape)
    got_nodes = {tuple(int(x) for x in np.unravel_index(i, shape)) for i in halo.nodes.tolist()}
    got_moves = {tuple(int(x) for x in np.unravel_index(i, shape)) + (int(k),)
                 for i, k in zip(halo.move_index.tolist(), halo.move_k.tolist())}
    want_nodes, want_moves = brute_halo(path, d, shape)
    assert got_nodes == want_nodes
    assert got_moves == want_moves


@pytest.mark.nojit
@settings(max_examples=40, deadline=None)
@given(paths())
def test_stamp_path_per_layer_equals_path_halo(path):
    shape = (3, 7, 7)
    S = Stencils.of(Tech.of(tech_design()), 1.0)
    halo = path_halo(path, S, shape)
    want_b = np.zeros(shape, dtype=bool)
    want_b.reshape(-1)[halo.nodes] = True
    want_f = np.zeros(shape, dtype=np.uint16)
    np.bitwise_or.at(want_f.reshape(-1), halo.move_index, (1 << halo.move_k).astype(np.uint16))
    b, f = np.zeros(shape, dtype=bool), np.zeros(shape, dtype=np.uint16)
    b2, f2 = np.zeros(shape, dtype=bool), np.zeros(shape, dtype=np.uint16)
    stamp_path(np.array(path), S, b, f, b2, f2)
    assert np.array_equal(b, want_b) and np.array_equal(f, want_f)
    assert np.array_equal(b2, want_b) and np.array_equal(f2, want_f)


def test_stamp_path_rejects_a_pair_without_via():
    d = tech_design(vias=VIAS[:1], shape=(3, 7, 7))
    d = Design(d.name, d.units, d.die, d.grid, d.rules, d.layers, d.vias[:1], (), ())
    S = Stencils.of(Tech.of(d), 1.0)
    z = np.zeros((3, 7, 7), dtype=bool), np.zeros((3, 7, 7), dtype=np.uint16)
    with pytest.raises(ValueError, match="no via"):
        stamp_path(np.array([(1, 1, 1), (2, 1, 1)]), S, *z, *z)
    with pytest.raises(ValueError, match="no via"):
        path_halo([(1, 1, 1), (2, 1, 1)], S, (3, 7, 7))


# ------------------------------------------------------------------------------------
# rasterise against brute force, per layer
# ------------------------------------------------------------------------------------


def brute_raster(d: Design, grid: GridGeometry):
    t = Tech.of(d)
    L, R, C = grid.shape
    blocked = np.zeros(grid.shape, dtype=bool)
    forb = np.zeros(grid.shape, dtype=np.uint16)
    X0, Y0, X1, Y1 = d.die
    die = box(*d.die)
    for lay in range(L):
        ly = t.layers[lay]
        for r in range(R):
            for c in range(C):
                x, y = grid.xy(r, c)
                if not die.contains(Point(x, y).buffer(ly.half - 2 * TOL, 64)):
                    blocked[lay, r, c] = True
    for ob in d.obstacles:
        g = ob.polygon
        x0, y0, x1, y1 = g.bounds
        ow = min(x1 - x0, y1 - y0)
        for lay in (range(L) if ob.layer is None else [d.layer_index(ob.layer)]):
            clr, metal, h = t.clear_centre(lay, ow), t.spacing(lay, ow), t.layers[lay].half
            for r in range(R):
                for c in range(C):
                    x, y = grid.xy(r, c)
                    if g.distance(Point(x, y)) < clr - TOL:
                        blocked[lay, r, c] = True
                    for k in range(8):
                        er, ec = r + DIRS[k][0], c + DIRS[k][1]
                        if not (0 <= er < R and 0 <= ec < C):
                            continue
                        bx, by = grid.xy(er, ec)
                        near = g.distance(LineString([(x, y), (bx, by)])) < clr - TOL or (
                            k % 2 == 1 and min(g.distance(octagon(x, y, h)), g.distance(octagon(bx, by, h)))
                            < clr - h - TOL)
                        if near:
                            forb[lay, r, c] |= 1 << k
                            forb[lay, er, ec] |= 1 << ((k + 4) % 8)
                    for j, v in t.vias_on(lay):
                        if g.distance(shifted(v.metal(lay), x, y)) < metal - TOL:
                            forb[j, r, c] |= 1 << UP
                            forb[j + 1, r, c] |= 1 << DOWN
    for j, v in enumerate(t.vias):
        for r in range(R):
            for c in range(C):
                x, y = grid.xy(r, c)
                if v is None or not all(die.buffer(TOL).contains(shifted(m, x, y)) for m in (v.bottom, v.top)):
                    forb[j, r, c] |= 1 << UP
                    forb[j + 1, r, c] |= 1 << DOWN
    forb[L - 1] |= 1 << UP
    forb[0] |= 1 << DOWN
    return blocked, forb


@pytest.mark.parametrize("cache", [True, False])
def test_rasterise_per_layer_brute_force(cache):
    table = SpacingTable((0.0,), (0.0, 1.0), ((0.2,), (0.6,)))
    obstacles = (
        Obstacle(box(1.2, 1.3, 1.9, 2.1), "M1", "obstacles[0]"),  # narrow: M1's own spacing
        Obstacle(box(3.1, 0.6, 4.4, 2.2), "M1", "obstacles[1]"),  # 1.3 wide: the table's wide row
        Obstacle(Polygon([(1.0, 4.2), (2.6, 4.4), (2.0, 5.6)]), "M2", "obstacles[2]"),
        Obstacle(box(4.6, 4.1, 5.2, 4.5), None, "obstacles[3]"),  # every layer, by its own rules
    )
    d = tech_design(obstacles=obstacles, table=table)
    grid = GridGeometry.of(d)
    got = rasterise(d, grid, cache=cache)
    want_b, want_f = brute_raster(d, grid)
    assert np.array_equal(got.blocked, want_b)
    assert np.array_equal(got.forbidden, want_f)
    # the wide obstacle keeps M1 wires further than the narrow one does
    assert Tech.of(d).clear_centre(0, 1.3) > Tech.of(d).clear_centre(0, 0.7)


# ------------------------------------------------------------------------------------
# design.json: per-layer rules and via rectangles
# ------------------------------------------------------------------------------------


def _dict():
    return {
        "name": "t", "die": [0, 0, 20, 20], "grid": {"pitch": 1.0},
        "rules": {"wire_width": 0.3, "spacing": 0.3},
        "layers": [{"name": "M1", "gds": [10, 0], "width": 0.2, "spacing": 0.25, "direction": "horizontal"},
                   {"name": "M2", "gds": [20, 0], "width": 0.4,
                    "spacing_table": {"widths": [0, 1.0], "spacings": [[0.3], [0.5]]}}],
        "vias": [{"name": "V1", "gds": [15, 0], "bottom": [-0.2, -0.15, 0.3, 0.15],
                  "cut": [-0.1, -0.1, 0.1, 0.1], "top": [-0.2, -0.3, 0.2, 0.45], "cut_spacing": 0.5}],
        "nets": [{"name": "a", "pins": [{"at": [2, 2]}, {"at": [10, 10], "layer": "M2"}]}],
    }


def test_load_per_layer_rules():
    d = load_design(_dict())
    t = Tech.of(d)
    assert (t.width(0), t.spacing(0), t.width(1), t.spacing(1)) == (0.2, 0.25, 0.4, 0.3)
    assert t.layers[0].direction == "horizontal"
    assert t.spacing(1, 2.0) == 0.5
    v = t.via(0)
    assert (v.bottom, v.cut, v.top, v.cut_spacing) == ((-0.2, -0.15, 0.3, 0.15), (-0.1, -0.1, 0.1, 0.1),
                                                       (-0.2, -0.3, 0.2, 0.45), 0.5)


@pytest.mark.parametrize("edit, path, fragment", [
    (lambda d: d["layers"][0].update(width=0), "layers[0].width", "> 0"),
    (lambda d: d["layers"][0].update(direction="up"), "layers[0].direction", "horizontal"),
    (lambda d: d["layers"][1].update(width=0.8), "layers[1]", "more than grid.pitch"),
    (lambda d: d["vias"][0].update(top=[-0.1, -0.3, 0.1, 0.45]), "vias[0].top", "narrower than M2"),
    (lambda d: d["vias"][0].update(bottom=[0.05, -0.15, 0.3, 0.15]), "vias[0].bottom", "via centre"),
    (lambda d: d["vias"][0].update(cut=[-0.1, -0.2, 0.1, 0.1]), "vias[0].cut", "not inside the bottom"),
    (lambda d: d["layers"][1].update(spacing_table={"widths": [0, 1], "spacings": [[0.3]]}),
     "layers[1].spacing_table.spacings", "2 row"),
    (lambda d: d["layers"][1].update(spacing_table={"widths": [0.1], "spacings": [[0.3]]}),
     "layers[1].spacing_table.widths[0]", "must be 0"),
])
def test_bad_per_layer_rules(edit, path, fragment):
    d = _dict()
    edit(d)
    with pytest.raises(DesignError) as ei:
        load_design(d)
    assert ei.value.path == path, ei.value
    assert fragment in ei.value.message, ei.value


def test_cut_spacing_within_one_path():
    """Two vias of one via layer along one path, closer than its cut spacing, are found
    (the router then searches again without the later, or the earlier, via site)."""
    from era_route.router import Router

    d = load_design({
        "name": "cuts", "die": [0, 0, 12, 12], "grid": {"pitch": 1.0},
        "rules": {"wire_width": 0.3, "spacing": 0.3},
        "layers": [{"name": "M1", "gds": [10, 0]}, {"name": "M2", "gds": [20, 0]}],
        "vias": [{"name": "V1", "gds": [15, 0], "size": 0.3, "cut_spacing": 1.5}],
        "nets": [{"name": "a", "pins": [{"at": [2.5, 2.5]}, {"at": [8.5, 2.5]}]}],
    })
    r = Router(d)
    up_down = np.array([(0, 2, 2), (1, 2, 2), (1, 2, 3), (1, 2, 4), (0, 2, 4)])
    assert r._cut_conflict(up_down) is None  # 2 pitches apart: cuts 1.7 apart >= 1.5
    close = np.array([(0, 2, 2), (1, 2, 2), (1, 2, 3), (0, 2, 3)])
    assert r._cut_conflict(close) == (0, (2, 3), (2, 2))  # 0.7 apart: the later one is named
    diag = np.array([(0, 2, 2), (1, 2, 2), (1, 3, 3), (0, 3, 3)])
    assert r._cut_conflict(diag) == (0, (3, 3), (2, 2))  # 1.41 - 0.3 = 1.11 < 1.5


def test_size_shorthand_smaller_than_the_wire_keeps_loading():
    """A design file that gives only a via `size` below the wire width (accepted before
    per-layer rules) still loads: the via's metal is grown to the wire width, the cut is
    the size square, and it routes clean on both checks."""
    import era_route as er

    d = _dict()
    d["vias"] = [{"name": "V1", "gds": [15, 0], "size": 0.1}]
    design = load_design(d)
    v = Tech.of(design).via(0)
    assert v.cut == pytest.approx((-0.05, -0.05, 0.05, 0.05))
    assert v.bottom == pytest.approx((-0.1, -0.1, 0.1, 0.1))  # M1's width 0.2
    assert v.top == pytest.approx((-0.2, -0.2, 0.2, 0.2))  # M2's width 0.4
    result = er.route(design)
    assert not result.failed
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        files = er.write_all(result, tmp, ["gds", "def"])
        assert er.check_gds(design, files["gds"]).ok
        assert er.check_def(design, files["def"], [files["lef"]]).ok
