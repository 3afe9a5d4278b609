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
    assert (merged.TOL, merged.AREA_TOL) == (check.TOL, check.AREA_TOL)


def test_a_net_beside_its_pin_is_routed_again_without_those_nodes(monkeypatch):
    """A's p1 lies below and to the right of p0: its first tree leaves p0 down column 25,
    one move along the pin before it turns (the octile path's straight step first, as on
    ispd18_test1's Metal1), 0.09 um from B's pin: too wide there. The router grows it again
    without those nodes: as short a tree, with no wide part next to B; without retries
    (RULE_RETRIES 0) the first tree stays."""
    from era_route import router as R

    d = design(0.09, a1=(3.06, 1.18))
    monkeypatch.setattr(R, "RULE_RETRIES", 0)
    first = Router(d)
    one = first.route_net(0)
    assert one.status == "routed"
    assert first.wide.check(0, first.sites[0], first.paths[0])[0] > 0
    monkeypatch.setattr(R, "RULE_RETRIES", 3)
    again = Router(d)
    two = again.route_net(0)
    assert two.status == "routed" and abs(two.length - one.length) < 1e-9
    assert again.wide.check(0, again.sites[0], again.paths[0])[0] == 0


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


@pytest.mark.parametrize("gap, a1", [(0.09, (3.06, 1.18)), (0.075, (3.06, 1.18)), (0.09, (2.30, 3.6))])
def test_routes_clean_by_merged_width_on_both_engines(tmp_path, gap, a1):
    d = design(gap, a1)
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
