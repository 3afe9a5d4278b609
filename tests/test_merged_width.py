"""A wire beside its own pin (issue 11): on a layer whose spacing table asks more from a
width on, a wire running along a narrower pin of its net, half over its side, merges with
it into copper that wide, which the checkers (both engines, by each net's merged copper)
then hold to the table's spacing from every other net's copper. The router finds such
copper next to other nets' pins (`merged.WideCopper`) and routes the net again without the
nodes that make it (`Router._route_tree`)."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

import era_route as er
from era_route import check, merged
from era_route.drc import klayout_check
from era_route.model import Design, GridSpec, Layer, Net, Pin, Rules, SpacingTable, ViaDef
from era_route.result import NetResult, RoutingResult
from era_route.router import Router
from era_route.wires import fill_geometry

#: ispd18_test1's Metal1: 0.06 um wires, 0.06 um spacing, 0.1 um from a width of 0.1 um
TABLE = SpacingTable(lengths=(0.0,), widths=(0.0, 0.1), spacings=((0.06,), (0.1,)))
W, P = 0.06, 0.095
COL_OFF, COL_IN = 24, 25  # x 2.28 (0.01 over A's pin: 0.13 um of copper), 2.375 (0.105 um)


def design(gap: float = 0.09, a1: tuple[float, float] = (2.30, 3.6)) -> Design:
    """A's pin p0 (0.08 um wide, x 2.30-2.38) sits `gap` from B's pin to its left; the
    grid's columns cut it off its centre (column 25, x 2.375, is its only column: a wire
    along it there is 0.105 um of copper with the pin). A's p1 has its lower left corner at
    `a1` (default: straight above p0)."""
    layers = (Layer("M1", (1, 0), width=W, spacing=0.06, spacing_table=TABLE),
              Layer("M2", (2, 0), width=0.07, spacing=0.07))
    via = ViaDef("V1", (3, 0), 0.07, "M1", "M2", bottom=(-0.035, -0.035, 0.035, 0.035),
                 cut=(-0.035, -0.035, 0.035, 0.035), top=(-0.035, -0.035, 0.035, 0.035))
    bx = 2.30 - gap - 0.08
    nets = (Net("A", (Pin(layer="M1", rect=(2.30, 2.0, 2.38, 2.5), path="A.p0"),
                      Pin(layer="M1", rect=(a1[0], a1[1], a1[0] + 0.08, a1[1] + 0.1), path="A.p1")), path="A"),
            Net("B", (Pin(layer="M1", rect=(bx, 2.0, bx + 0.08, 2.5), path="B.p0"),
                      Pin(layer="M1", rect=(0.5, 2.2, 0.58, 2.3), path="B.p1")), path="B"))
    return Design("merged", "um", (0.0, 0.0, 5.0, 5.0), GridSpec(P, (0.0, 0.0)), Rules(W, 0.06, 1.0),
                  layers, (via,), (), nets)


def tabbed(gap: float = 0.09, a1: tuple[float, float] = (3.06, 1.18)) -> Design:
    """`design` with A's p0 as ispd18_test1's cell pins are drawn: a 0.08 um bar (x 2.29-2.37)
    that no column of nodes crosses, and a tab at its top (to x 2.41) that holds its one
    entry node (row 26, column 25, x 2.375, 0.005 um right of the bar): a wire that leaves
    the pin down column 25 runs along the bar, 0.115 um of copper with it."""
    import dataclasses

    d = design(gap, a1)
    bar, tab = (2.29, 2.0, 2.37, 2.5), (2.29, 2.42, 2.41, 2.5)
    p0 = Pin(layer="M1", rect=bar, shapes=(("M1", bar), ("M1", tab)), path="A.p0")
    bx = bar[0] - gap - 0.08
    b0 = Pin(layer="M1", rect=(bx, 2.0, bx + 0.08, 2.5), path="B.p0")
    a, b = d.nets
    return dataclasses.replace(d, nets=(dataclasses.replace(a, pins=(p0, a.pins[1])),
                                        dataclasses.replace(b, pins=(b0, b.pins[1]))))


def _path(col: int) -> np.ndarray:
    """A's wire: up `col` from beside p0 to p1's row, then into p1 (column 25)."""
    cells = [(0, r, col) for r in range(21, 39)]
    if col != COL_IN:
        cells.append((0, 38, COL_IN))
    return np.array(cells, dtype=np.int64)


@pytest.mark.parametrize("col, gap, wide", [
    (COL_IN, 0.09, True),  # 0.105 um beside B at 0.09 um: too close
    (COL_IN, 0.10, False),  # ... at 0.10 um: the row's spacing, kept
    (COL_OFF, 0.10, True),  # 0.13 um of copper reaching 0.05 um from B
    (COL_OFF, 1.00, False),  # ... with B far away
])
def test_too_wide_finds_what_the_checker_finds(tmp_path, col, gap, wide):
    """A's wire up a column along its pin p0: `too_wide` counts a wide part, and names the
    wire's nodes along the pin, exactly when the checkers (the GDS and the DEF, by merged
    copper) report a spacing violation for it between A and B."""
    d = design(gap)
    router = Router(d)
    path = _path(col)
    count, nodes, _ = router.wide.check(0, router.sites[0], [path])
    assert (count > 0) == wide
    if wide:
        assert len(nodes) and {tuple(n) for n in nodes.tolist()} <= {tuple(n) for n in path.tolist()}
        ys = router.grid.xy(nodes[:, 1], nodes[:, 2])[1]
        assert ys.min() >= 2.0 - W and ys.max() <= 2.5 + W  # beside the pin, not the whole wire
    else:
        assert not len(nodes)
    net = NetResult("A", "routed", 2)
    fill_geometry(net, d, router.grid, router.sites[0], [path])
    res = RoutingResult(d, [net, NetResult("B", "failed", 2, reason="not routed here")], "era", "given")
    files = er.write_all(res, tmp_path, ["gds", "def"])
    for report in (er.check_gds(d, files["gds"]), er.check_def(d, files["def"], [files["lef"]])):
        assert bool(report.spacing) == wide, report.summary()
        assert all({v.what_a, v.what_b} == {"A", "B"} for v in report.spacing)


def test_constants_are_the_checkers():
    from era_route import pins

    assert (merged.TOL, merged.AREA_TOL, pins.WIDE_TOL) == (check.TOL, check.AREA_TOL, check.TOL)


def _checked(tmp_path, d: Design, router: Router) -> list:
    """Both checkers' reports on net A as `router` routed it (B not routed)."""
    net = NetResult("A", "routed", 2)
    fill_geometry(net, d, router.grid, router.sites[0], router.paths[0])
    res = RoutingResult(d, [net, NetResult("B", "failed", 2, reason="not routed here")], "era", "given")
    files = er.write_all(res, tmp_path, ["gds", "def"])
    return [er.check_gds(d, files["gds"], ["B"]), er.check_def(d, files["def"], [files["lef"]], ["B"])]


def test_a_net_beside_its_pin_is_routed_again_without_those_nodes(monkeypatch, tmp_path):
    """A's p0 is entered at its tab only (`tabbed`): the first tree runs down column 25
    along the bar, 0.115 um of copper with it, 0.09 um from B's pin: too wide there, for
    the router and both checkers. The router grows it again without those nodes: as short
    a tree, clean for all three; without retries (RULE_RETRIES 0) the first tree stays."""
    from era_route import router as R

    d = tabbed(0.09)
    monkeypatch.setattr(R, "RULE_RETRIES", 0)
    first = Router(d)
    one = first.route_net(0)
    assert one.status == "routed"
    assert [tuple(c) for c in first.paths[0][0][:3].tolist()] == [(0, 26, 25), (0, 25, 25), (0, 24, 25)]
    assert first.wide.check(0, first.sites[0], first.paths[0])[0] > 0
    assert all(len(rep.spacing) == 1 and rep.spacing[0].layer == "M1" for rep in _checked(tmp_path / "1", d, first))
    monkeypatch.setattr(R, "RULE_RETRIES", 3)
    again = Router(d)
    two = again.route_net(0)
    assert two.status == "routed" and abs(two.length - one.length) < 1e-9
    assert again.wide.check(0, again.sites[0], again.paths[0])[0] == 0
    assert all(rep.ok for rep in _checked(tmp_path / "2", d, again))


def test_a_wire_leaving_its_pin_is_not_called_wide(tmp_path):
    """A's first tree leaves p0 (entered anywhere along it) from its lowest node, one move
    down column 25 and then at 45 degrees: its copper beside the pin is 0.09 um long, the
    wire ending flat at the node in the pin as the files draw it, so nothing of it is 0.1 um
    wide. The router reads it as the checkers do: no problem, no retry."""
    d = design(0.09, a1=(3.06, 1.18))
    router = Router(d)
    grown = []
    real = router._grow_tree
    router._grow_tree = lambda *a, **k: grown.append(1) or real(*a, **k)
    assert router.route_net(0).status == "routed"
    assert [tuple(c) for c in router.paths[0][0][:3].tolist()] == [(0, 22, 25), (0, 21, 25), (0, 20, 26)]
    assert router.wide.check(0, router.sites[0], router.paths[0])[0] == 0 and len(grown) == 1
    assert all(rep.ok for rep in _checked(tmp_path, d, router))


def _counting(monkeypatch, router) -> list:
    """(reason, expanded) of each tree `router` grows from now on."""
    grown = []
    real = router._grow_tree

    def counted(*args, **kw):
        out = real(*args, **kw)
        grown.append((out[2], out[1]))
        return out

    monkeypatch.setattr(router, "_grow_tree", counted)
    return grown


def test_a_tree_that_cannot_do_better_is_kept(monkeypatch):
    """Where every tree is too wide (here: every node of every tree called so), the net
    still routes, by its first tree, after RULE_RETRIES more (its pins keep their entry
    nodes, and the ways into them, whatever is called too wide)."""
    from era_route import router as R

    d = design(0.09, a1=(3.06, 1.18))
    monkeypatch.setattr(R, "RULE_RETRIES", 0)
    plain = Router(d)
    plain.route_net(0)
    monkeypatch.setattr(R, "RULE_RETRIES", 3)
    router = Router(d)
    grown = _counting(monkeypatch, router)
    monkeypatch.setattr(router.wide, "check", lambda i, sites, paths: (1, np.concatenate(paths), []))
    res = router.route_net(0)
    assert res.status == "routed" and len(grown) == 4 and all(reason is None for reason, _ in grown)
    assert len(router.paths[0]) == len(plain.paths[0])
    for a, b in zip(router.paths[0], plain.paths[0]):
        np.testing.assert_array_equal(a, b)


def test_retries_are_bounded(monkeypatch):
    """Each retry expands at most RETRY_EFFORT times what the net's trees took so far (at
    least RETRY_FLOOR), plus the kernel's one: here 1 and 1, so a retry that must go round
    the nodes of the first tree outside its pins may not take more than the first did."""
    from era_route import router as R

    d = design(0.09, a1=(3.06, 1.18))
    monkeypatch.setattr(R, "RETRY_EFFORT", 1)
    monkeypatch.setattr(R, "RETRY_FLOOR", 1)
    router = Router(d)
    grown = _counting(monkeypatch, router)
    inside = {tuple(n) for s in router.sites[0] for n in s.nodes.tolist()}

    def outside(i, sites, paths):
        cells = np.concatenate(paths)
        return 1, cells[[tuple(c) not in inside for c in cells.tolist()]], []

    monkeypatch.setattr(router.wide, "check", outside)
    assert router.route_net(0).status == "routed"
    assert len(grown) >= 2
    for k in range(1, len(grown)):
        spent = sum(e for _, e in grown[:k])
        assert grown[k][1] <= max(spent, 1) + 1


@pytest.mark.parametrize("make, gap, a1", [(design, 0.09, (3.06, 1.18)), (design, 0.075, (3.06, 1.18)),
                                           (design, 0.09, (2.30, 3.6)), (tabbed, 0.09, (3.06, 1.18)),
                                           (tabbed, 0.075, (2.06, 1.18))])
def test_routes_clean_by_merged_width_on_both_engines(tmp_path, make, gap, a1):
    d = make(gap, a1)
    result = er.route(d)
    assert not result.failed, [n.reason for n in result.failed]
    files = er.write_all(result, tmp_path, ["gds", "def"])
    for report in (er.check_gds(d, files["gds"]), er.check_def(d, files["def"], [files["lef"]]),
                   klayout_check(d, files["gds"]), klayout_check(d, files["def"], [files["lef"]])):
        assert report.ok, report.summary()


def test_area_bound_holds_the_copper_built():
    """`_area_bound` (which lets `too_wide` skip a layer) is never below the area of the
    copper `_layer_copper` builds: random walks of 8-moves and vias on the example's grid."""
    from era_route.merged import _area_bound, _layer_copper

    d = design(0.09)
    router = Router(d)
    rng = np.random.default_rng(11)
    moves = [(0, 1, 0), (0, 1, 1), (0, 0, 1), (0, -1, 1), (0, -1, 0), (0, -1, -1), (0, 0, -1), (0, 1, -1),
             (1, 0, 0), (-1, 0, 0)]
    for _ in range(40):
        cells = [(0, 22, 25)]
        for _ in range(int(rng.integers(1, 30))):
            for _try in range(10):
                m = moves[int(rng.integers(len(moves)))]
                nxt = tuple(a + b for a, b in zip(cells[-1], m))
                if 0 <= nxt[0] < 2 and nxt not in cells:
                    cells.append(nxt)
                    break
        path = np.array(cells, dtype=np.int64)
        for lay in (0, 1):
            pins, wired = _layer_copper(router, router.sites[0], [path], lay)
            parts = pins + [gm for gm, _, _ in wired]
            area = shapely.union_all(parts).area if parts else 0.0
            assert _area_bound(router, router.sites[0], [path], lay) >= area - 1e-12


def _with_c(d: Design, path: np.ndarray, grid) -> Design:
    """`d` with a net C whose two pins (0.06 um squares) sit on the ends of `path`."""
    import dataclasses

    xs, ys = grid.xy(path[[0, -1], 1], path[[0, -1], 2])
    pins = tuple(Pin(layer="M1", rect=(float(x) - 0.03, float(y) - 0.03, float(x) + 0.03, float(y) + 0.03),
                     path=f"C.p{k}") for k, (x, y) in enumerate(zip(xs, ys)))
    return dataclasses.replace(d, nets=d.nets + (Net("C", pins, path="C"),))


@pytest.mark.parametrize("step, start", [((1, 1), (11, 14)), ((1, 1), (11, 17)), ((1, 1), (27, 26)),
                                         ((1, -1), (11, 32)), ((1, -1), (21, 22))])
def test_routed_copper_next_to_wide_copper_either_way_round(tmp_path, step, start):
    """A's wire up column 24 is 0.13 um of copper with its pin (B is far: nothing of the
    design's next to it). C's 45-degree wire (ten nodes from `start` by `step`) passes it
    0.06 um or more away: 0.087, 0.104, 0.080, 0.087 and 0.118 um from its wide part.
    Whichever of A and C is routed first, their two checks (the first's alone, the later's
    with the first routed) count a problem exactly when the checkers report A and C closer
    than the table's 0.1 um (C's pins count too: at (11, 17) its end pin is 0.092 um from
    A's wide part)."""
    from era_route.grid import GridGeometry

    base = design(1.0)
    grid = GridGeometry.of(base)
    a_path = _path(COL_OFF)
    c_path = np.array([(0, start[0] + t * step[0], start[1] + t * step[1]) for t in range(10)], dtype=np.int64)
    d = _with_c(base, c_path, grid)
    router = Router(d)
    c = len(d.nets) - 1
    found = []
    for first, later, fp, lp in ((0, c, a_path, c_path), (c, 0, c_path, a_path)):
        r = Router(d)
        n = r.wide.check(first, r.sites[first], [fp])[0]
        r._commit([fp])
        r._register(first, [fp])
        found.append(n + r.wide.check(later, r.sites[later], [lp])[0])
    nets = []
    for k, p in ((0, a_path), (c, c_path)):
        res = NetResult(d.nets[k].name, "routed", 2)
        fill_geometry(res, d, router.grid, router.sites[k], [p])
        nets.append(res)
    nets.append(NetResult("B", "failed", 2, reason="not routed here"))
    files = er.write_all(RoutingResult(d, nets, "era", "given"), tmp_path, ["gds", "def"])
    reports = [er.check_gds(d, files["gds"]), er.check_def(d, files["def"], [files["lef"]])]
    ac = [[v for v in rep.spacing if {v.what_a, v.what_b} == {"A", "C"}] for rep in reports]
    assert not any(rep.shorts for rep in reports)
    near = bool(ac[0]) or bool(ac[1])
    assert (found[0] > 0) == near and (found[1] > 0) == near, (found, [r.summary() for r in reports])


def test_setup_copper_holds_the_pins_stubs():
    """What is there before any wire includes the stub from a point pin to its grid node
    (with the router's sites), not only pin shapes: a point near the stub's middle is
    within 1 nm of net D's copper with the sites, and of nothing without them."""
    import dataclasses

    from era_route.merged import SetupCopper

    base = design(1.0)
    pins = (Pin(layer="M1", at=(1.0, 1.0), path="D.p0"), Pin(layer="M1", at=(1.5, 1.0), path="D.p1"))
    d = dataclasses.replace(base, nets=base.nets + (Net("D", pins, path="D"),))
    router = Router(d)
    site = router.sites[2][0]
    assert site.stub is not None
    (x0, y0), (x1, y1) = site.stub[0], site.stub[-1]
    probe = np.array([shapely.Point((x0 + x1) / 2.0, (y0 + y1) / 2.0)], dtype=object)
    assert SetupCopper(d, router.sites).foreign_within(0, probe, 0.001, 0)[0]
    assert not SetupCopper(d, router.sites).foreign_within(0, probe, 0.001, 2)[0]  # D's own copper
    assert not SetupCopper(d).foreign_within(0, probe, 0.001, 0)[0]


def test_a_connection_ends_where_it_first_reaches_the_goal_pin():
    """A long goal pin (rows 10-30 of column 25) whose nearest node to the first pin is its
    lowest, walled off on both layers up to row 26: the search to that node comes round
    over the wall and would run down inside the pin. The connection ends at the first node
    of the pin it reaches."""
    from era_route.model import Obstacle
    from shapely.geometry import box

    layers = (Layer("M1", (1, 0), width=W, spacing=0.06), Layer("M2", (2, 0), width=0.07, spacing=0.07))
    via = ViaDef("V1", (3, 0), 0.07, "M1", "M2", bottom=(-0.035, -0.035, 0.035, 0.035),
                 cut=(-0.035, -0.035, 0.035, 0.035), top=(-0.035, -0.035, 0.035, 0.035))
    y = lambda r: r * P  # noqa: E731
    nets = (Net("A", (Pin(layer="M1", rect=(3.3, y(10) - 0.03, 3.36, y(10) + 0.03), path="A.p0"),
                      Pin(layer="M1", rect=(2.34, y(10) - 0.02, 2.42, y(30) + 0.02), path="A.p1")), path="A"),)
    wall = Obstacle(box(2.6, 0.0, 2.7, y(26)), None, "obstacles[0]")  # right of the pin, up to row 26
    d = Design("trim", "um", (0.0, 0.0, 5.0, 5.0), GridSpec(P, (0.0, 0.0)), Rules(W, 0.06, 1.0),
               layers, (via,), (wall,), nets)
    router = Router(d)
    assert router.route_net(0).status == "routed"
    pin_nodes = {tuple(n) for n in router.sites[0][1].nodes.tolist()}  # the long pin, the goal
    p1_nodes = {tuple(n) for n in router.sites[0][0].nodes.tolist()}
    (path,) = [p for p in router.paths[0] if len(p) > 1]
    cells = [tuple(n) for n in path.tolist()]
    ends = {cells[0], cells[-1]}
    assert ends & pin_nodes and ends & p1_nodes
    assert sum(c in pin_nodes for c in cells) == 1 and sum(c in p1_nodes for c in cells) == 1
    assert min(r for _, r, _ in ends & pin_nodes) >= 26  # reached over the wall's top, and stopped there


def test_copper_meeting_edge_to_edge_merges_into_one_wide_part():
    """A wire's side at x + w/2 and a via pad's at x' - h are one coordinate computed two
    ways (12.83 + 0.03 and 12.925 - 0.065 differ by 1e-15): merged, the pieces make one
    polygon, and the 0.1 um square their corner holds is a wide part, as the checkers see it
    in database units (ispd18_test1's net111 beside inst2877/B0). A plain union leaves them
    apart."""
    import shapely
    from shapely.geometry import LineString, box

    from era_route.tech import merge, wide_part
    wire = LineString([(12.83, 86.305), (12.83, 86.9)]).buffer(0.03, cap_style="square", join_style="mitre")
    pad = box(12.925 - 0.065, 86.605, 12.925 + 0.065, 86.675)
    diag = LineString([(12.83, 86.735), (12.925, 86.64)]).buffer(0.03, cap_style="square", join_style="mitre")
    assert 12.83 + 0.03 != 12.925 - 0.065
    assert shapely.union_all([wire, pad]).geom_type == "MultiPolygon"  # the crack
    assert merge([wire, pad]).geom_type == "Polygon"
    wide = wide_part(np.array([merge([wire, pad, diag])], dtype=object), 0.1, 0.001)[0]
    assert not wide.is_empty and wide.bounds[0] <= 12.8 + 1e-6 and wide.bounds[2] >= 12.9 - 1e-6
    assert wide_part(np.array([shapely.union_all([wire, pad, diag])], dtype=object), 0.1, 0.001)[0].is_empty


def _jog_pin(bx: float, off: float) -> Pin:
    """B's p0 as two 0.08 um bars, as ISPD 2018 draws some cell pins: x bx..bx+0.08 over
    y 2.0-2.5, and `off` um to the right over y 2.38-2.9. Where they overlap (0.12 um of
    height) their union is 0.08 + `off` wide."""
    lo, hi = (bx, 2.0, bx + 0.08, 2.5), (bx + off, 2.38, bx + off + 0.08, 2.9)
    return Pin(layer="M1", rect=lo, shapes=(("M1", lo), ("M1", hi)), path="B.p0")


@pytest.mark.parametrize("off, wide", [(0.02, True), (0.04, True), (0.018, True), (0.017, False), (0.0, False)])
def test_pin_wide_parts_of_a_jog(off, wide):
    """Two 0.08 um bars that overlap by 0.12 um, offset by 0.02 um or more (less the
    checkers' 1 nm each side), are 0.1 um wide where they overlap: `pin_wide_parts`
    returns that part, at the table row of 0.1 um, within the pin; one bar gives nothing."""
    from era_route.pins import pin_wide_parts

    d = design(0.09)
    got = pin_wide_parts(d, _jog_pin(1.0, off))
    assert bool(got) == wide
    for lay, gm, wi in got:
        assert lay == 0 and wi == 0.1 and gm.area > 0
        assert shapely.box(1.0, 2.38, 1.16, 2.5).buffer(1e-9).contains(gm)
    assert not pin_wide_parts(d, Pin(layer="M1", rect=(1.0, 2.0, 1.08, 2.5), path="B.p0"))


def test_pin_wide_parts_beside_a_wide_shape_and_below_a_row():
    """A shape of the pin that is wide by itself (a 0.12 um pad far off) hides nothing of
    the jog's wide part; a shape 0.0995 um wide, which the checkers call 0.1 um wide (less
    their 1 nm each side) but a table lookup by its width does not, gives its wide part
    too; a 0.12 um pad alone (its own width reserves it at 0.1 um) gives none."""
    import dataclasses

    from era_route.pins import pin_wide_parts

    d = design(0.09)
    jog = _jog_pin(1.0, 0.02)
    pad = ("M1", (3.0, 3.0, 3.12, 3.12))
    got = pin_wide_parts(d, dataclasses.replace(jog, shapes=jog.shapes + (pad,)))
    assert len(got) == 1 and shapely.box(1.0, 2.38, 1.1, 2.5).buffer(1e-9).contains(got[0][1])
    near = (("M1", (1.0, 1.0, 1.0995, 1.5)), ("M1", (1.0, 1.6, 1.08, 1.8)))
    got = pin_wide_parts(d, Pin(layer="M1", rect=near[0][1], shapes=near, path="B.p0"))
    assert len(got) == 1 and got[0][2] == 0.1 and abs(got[0][1].area - 0.0995 * 0.5) < 1e-9
    assert not pin_wide_parts(d, Pin(layer="M1", rect=pad[1], shapes=(pad, ("M1", (1.0, 1.6, 1.08, 1.8))),
                                     path="B.p0"))


def test_other_nets_keep_the_table_spacing_from_a_wide_pin_part(monkeypatch, tmp_path):
    """B's p0 is a jog of two bars, 0.1 um wide where they overlap (x 1.975-2.075, y
    2.38-2.5). A's pins lie straight above and below it on column 23 (x 2.185), whose wire
    edge is 0.08 um from the upper bar (enough for a 0.08 um shape) and from the overlap
    (not enough for its 0.1 um). The router keeps A's copper 0.1 um from the wide part
    (B's reservation holds it to the row's spacing) and both checkers find it clean.
    Without the wide parts in the reservation A goes straight up the column, and both
    checkers report A and B."""
    import dataclasses

    from era_route import pins

    base = design(1.0)
    a, b = base.nets
    a0 = Pin(layer="M1", rect=(2.145, 1.0, 2.225, 1.1), path="A.p0")
    a1 = Pin(layer="M1", rect=(2.145, 3.3, 2.225, 3.4), path="A.p1")
    d = dataclasses.replace(base, nets=(dataclasses.replace(a, pins=(a0, a1)),
                                        dataclasses.replace(b, pins=(_jog_pin(1.975, 0.02), b.pins[1]))))
    assert abs(23 * P - W / 2 - 2.075 - 0.08) < 1e-9
    wide = shapely.box(1.975, 2.38, 2.075, 2.5)
    for keep in (True, False):
        if not keep:
            monkeypatch.setattr(pins, "pin_wide_parts", lambda design, pin: [])
        router = Router(d)
        assert router.route_net(0).status == "routed"
        wires = [np.column_stack(router.grid.xy(p[:, 1], p[:, 2])) for p in router.paths[0]]
        copper = shapely.union_all([shapely.LineString(xy).buffer(W / 2, cap_style="flat") for xy in wires])
        reports = _checked(tmp_path / str(keep), d, router)
        if keep:
            assert copper.distance(wide) >= 0.1 - 1e-6
            assert all(rep.ok for rep in reports), [rep.summary() for rep in reports]
        else:
            assert abs(copper.distance(wide) - 0.08) < 1e-6
            assert all([(v.what_a, v.what_b) for v in rep.spacing] == [("A", "B")] for rep in reports), \
                [rep.summary() for rep in reports]


def test_wire_pieces_are_the_gds_copper():
    """`minarea.wire_pieces` (the router's reading of a wire's copper) draws what the GDS
    writer draws for the same points (`outputs.gds.wire_piece`, in nm), step by step and
    in all (the steps' union taken the same way, by shapely): random octilinear
    polylines that do not come back beside themselves (90-, 45- and 135-degree bends, long
    runs), at origins from 0 to 1234.567 um, with even and odd widths, agree to 1e-6 um both
    ways. (Points off the nanometre grid, which the writers round, are not: nodes are on it.)
    (The square-ended, mitred model it replaces missed the octagon's corners outside a
    45-degree bend, and held half a width too much at every end.)"""
    import klayout.db as db

    from era_route.minarea import wire_pieces
    from era_route.outputs.gds import wire_piece

    rng = np.random.default_rng(5)
    steps = [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)]
    tried = 0
    for origin, w in [(1.0, W), (150.0, W), (1234.567, W), (0.047, 0.051), (7.3, 0.1)]:
        for _ in range(40):
            pts = [(0, 0)]
            for _ in range(int(rng.integers(1, 12))):  # straight runs, none next to the path so far
                n = int(rng.integers(1, 6))
                for k in rng.permutation(8).tolist():
                    dx, dy = steps[k]
                    run = [(pts[-1][0] + dx * t, pts[-1][1] + dy * t) for t in range(1, n + 1)]
                    if all(max(abs(a - x), abs(b - y)) > 1 for a, b in run for x, y in pts[:-1]):
                        pts += run
                        break
            if len(pts) < 2:
                continue
            xy = np.array(pts, dtype=float) * P + origin
            tried += 1
            pieces = []
            for a, b in zip(xy[:-1].tolist(), xy[1:].tolist()):
                shape = wire_piece(tuple(a), tuple(b), w)
                poly = shape.polygon() if isinstance(shape, db.Path) else shape
                pieces.append(shapely.Polygon([(p.x * 0.001, p.y * 0.001) for p in poly.each_point_hull()]))
                one = wire_pieces(np.array([a[0], b[0]]), np.array([a[1], b[1]]), w)
                assert one.buffer(1e-6).contains(pieces[-1]) and pieces[-1].buffer(1e-6).contains(one), (a, b, w)
            mine, theirs = wire_pieces(xy[:, 0], xy[:, 1], w), shapely.union_all(pieces)
            assert mine.buffer(1e-6).contains(theirs) and theirs.buffer(1e-6).contains(mine), (origin, w, pts)
    assert tried > 150
