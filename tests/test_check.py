"""Tests of the independent checker, on GDS files written by hand with klayout.db."""

from __future__ import annotations

import math

import klayout.db as db
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, box

from era_route.check import TOL, check_gds, check_result_geometry
from era_route.errors import CheckError
from era_route.model import Design, GridSpec, Layer, Net, Obstacle, Pin, Rules, ViaDef

W = 0.2  # wire width
S = 0.2  # spacing
VIA = 0.3


def make_design(nets, obstacles=(), die=(0.0, 0.0, 20.0, 20.0), name="top") -> Design:
    """nets: {name: [Pin, ...]}."""
    return Design(
        name=name,
        units="um",
        die=die,
        grid=GridSpec(pitch=0.5, origin=(0.0, 0.0)),
        rules=Rules(wire_width=W, spacing=S, via_cost=1.0),
        layers=(Layer("M1", (10, 0)), Layer("M2", (20, 0))),
        vias=(ViaDef("V12", (15, 0), VIA, "M1", "M2"),),
        obstacles=tuple(obstacles),
        nets=tuple(
            Net(n, tuple(pins), path=f"nets[{i}]") for i, (n, pins) in enumerate(nets.items())
        ),
    )


def P(layer, x, y, path=""):
    return Pin(layer=layer, at=(x, y), path=path)


def write_gds(path, design: Design, wires=(), vias=(), extra=None, prop=True):
    """wires: (net, layer, [(x, y), ...]); vias: (net, via_index, x, y). Follows the conventions."""
    ly = db.Layout()
    ly.dbu = 0.001
    top = ly.create_cell(design.name)
    lay = {l.name: l for l in design.layers}

    def li(gds):
        return ly.layer(gds[0], gds[1])

    x0, y0, x1, y1 = design.die
    top.shapes(ly.layer(0, 0)).insert(db.DBox(x0, y0, x1, y1))
    for net, lname, pts in wires:
        L, D = lay[lname].gds
        p = db.DPath([db.DPoint(x, y) for x, y in pts], W, W / 2, W / 2, True)
        s = top.shapes(li((L, D))).insert(p)
        if prop:
            s.set_property(1, net)
        top.shapes(li((L, D))).insert(db.DText(net, db.DTrans(db.DVector(*pts[0]))))
    for net, vi, x, y in vias:  # a via: its metal square on both layers and its cut
        vd = design.vias[vi]
        h = vd.size / 2
        for gds in (lay[vd.lower].gds, vd.gds, lay[vd.upper].gds):
            s = top.shapes(li(gds)).insert(db.DBox(x - h, y - h, x + h, y + h))
            if prop:
                s.set_property(1, net)
    for net in design.nets:
        for pin in net.pins:
            L, D = lay[pin.layer].gds
            if pin.rect is not None:
                b = db.DBox(*pin.rect)
            else:
                x, y = pin.at
                b = db.DBox(x - W / 2, y - W / 2, x + W / 2, y + W / 2)
            s = top.shapes(li((L, D + 1))).insert(b)
            s.set_property(1, net.name)
    for ob in design.obstacles:
        targets = design.layers if ob.layer is None else [lay[ob.layer]]
        for l in targets:
            L, D = l.gds
            top.shapes(li((L, D + 2))).insert(
                db.DPolygon([db.DPoint(x, y) for x, y in ob.polygon.exterior.coords[:-1]])
            )
    if extra:
        extra(ly, top)
    ly.write(str(path))
    return path


# --------------------------------------------------------------------------- basic cases


def two_parallel(offset):
    """Net A along y=5, net B along y=5+offset, both on M1 from x=2 to x=10."""
    d = make_design(
        {
            "A": [P("M1", 2, 5), P("M1", 10, 5)],
            "B": [P("M1", 2, 5 + offset), P("M1", 10, 5 + offset)],
        }
    )
    wires = [("A", "M1", [(2, 5), (10, 5)]), ("B", "M1", [(2, 5 + offset), (10, 5 + offset)])]
    return d, wires


def test_clean_layout(tmp_path):
    d, wires = two_parallel(1.0)
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, wires))
    assert rep.ok, rep.summary()
    assert "OK" in rep.summary()
    assert rep.stats["pieces"] == 2


def test_short(tmp_path):
    d, wires = two_parallel(0.15)  # wires overlap
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, wires))
    assert not rep.ok
    assert [(s.net_a, s.net_b, s.layer) for s in rep.shorts] == [("A", "B", "M1")]
    assert rep.spacing == []
    x, y = rep.shorts[0].location
    assert 2 <= x <= 10 and 5 <= y <= 5.15
    assert "shorts" in rep.summary()


def test_crossing_short(tmp_path):
    d = make_design({"A": [P("M1", 2, 5), P("M1", 10, 5)], "B": [P("M1", 6, 2), P("M1", 6, 8)]})
    wires = [("A", "M1", [(2, 5), (10, 5)]), ("B", "M1", [(6, 2), (6, 8)])]
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, wires))
    assert len(rep.shorts) == 1
    assert rep.shorts[0].location == pytest.approx((6, 5))
    # the same on different layers is fine
    wires = [("A", "M1", [(2, 5), (10, 5)]), ("B", "M2", [(6, 2), (6, 8)])]
    d2 = make_design({"A": [P("M1", 2, 5), P("M1", 10, 5)], "B": [P("M2", 6, 2), P("M2", 6, 8)]})
    assert check_gds(d2, write_gds(tmp_path / "b.gds", d2, wires)).ok


def test_spacing_violation_between_nets(tmp_path):
    d, wires = two_parallel(W + S - 0.05)
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, wires))
    assert rep.shorts == []
    assert len(rep.spacing) == 1
    v = rep.spacing[0]
    assert (v.what_a, v.what_b, v.layer) == ("A", "B", "M1")
    assert v.distance == pytest.approx(S - 0.05, abs=1e-9)
    assert v.required == S
    assert len(rep.spacing_locations) == 1


def test_spacing_exactly_at_rule_is_clean(tmp_path):
    d, wires = two_parallel(W + S)
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, wires))
    assert rep.ok, rep.summary()


def test_spacing_within_gds_tolerance_is_clean(tmp_path):
    d, wires = two_parallel(W + S - TOL / 2)  # rounds to the 1 nm grid
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, wires))
    assert rep.ok, rep.summary()


def test_diagonal_passes_close_to_node(tmp_path):
    # A runs 45 degrees from (0,0) to (2,2) (grid pitch 0.5); B's node at (1, 1.5) is 0.354
    # from A's spine, so copper is 0.354 - 0.2 = 0.154 apart: a violation no axis check sees.
    d = make_design(
        {"A": [P("M1", 0.5, 0.5), P("M1", 2.5, 2.5)], "B": [P("M1", 1.5, 2.0), P("M1", 1.5, 4)]}
    )
    wires = [("A", "M1", [(0.5, 0.5), (2.5, 2.5)]), ("B", "M1", [(1.5, 2.0), (1.5, 4)])]
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, wires))
    assert rep.shorts == []
    assert len(rep.spacing) == 1
    v = rep.spacing[0]
    assert v.distance == pytest.approx(0.5 / math.sqrt(2) - W, abs=1e-6)
    # one grid step further away it is clean: 0.707 - 0.2
    d = make_design(
        {"A": [P("M1", 0.5, 0.5), P("M1", 2.5, 2.5)], "B": [P("M1", 1.5, 2.5), P("M1", 1.5, 4)]}
    )
    wires = [("A", "M1", [(0.5, 0.5), (2.5, 2.5)]), ("B", "M1", [(1.5, 2.5), (1.5, 4)])]
    # B's pin at (1.5, 2.5) vs A's end at (2.5, 2.5): 1.0 - 0.2 apart; fine.
    assert check_gds(d, write_gds(tmp_path / "b.gds", d, wires)).ok


def test_wire_too_close_to_obstacle(tmp_path):
    ob = Obstacle(box(4, 5.2, 6, 7), "M1", "obstacles[0]")  # 0.1 from A's copper edge (5.1)
    d = make_design({"A": [P("M1", 2, 5), P("M1", 10, 5)]}, obstacles=[ob])
    wires = [("A", "M1", [(2, 5), (10, 5)])]
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, wires))
    assert len(rep.spacing) == 1
    v = rep.spacing[0]
    assert (v.what_a, v.what_b, v.layer) == ("A", "<obstacle obstacles[0]>", "M1")
    assert v.distance == pytest.approx(0.1, abs=1e-9)
    # on M2 the same obstacle does not matter
    ob2 = Obstacle(box(4, 5.2, 6, 7), "M2", "obstacles[0]")
    d2 = make_design({"A": [P("M1", 2, 5), P("M1", 10, 5)]}, obstacles=[ob2])
    assert check_gds(d2, write_gds(tmp_path / "b.gds", d2, wires)).ok


def test_wire_through_obstacle(tmp_path):
    ob = Obstacle(box(4, 4, 6, 6), "M1", "obstacles[0]")
    d = make_design({"A": [P("M1", 2, 5), P("M1", 10, 5)]}, obstacles=[ob])
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, [("A", "M1", [(2, 5), (10, 5)])]))
    assert len(rep.spacing) == 1 and rep.spacing[0].distance == 0.0
    assert rep.shorts == []


def test_obstacle_without_layer_blocks_layer_2(tmp_path):
    ob = Obstacle(box(4, 5.2, 6, 7), None, "obstacles[0]")
    d = make_design({"A": [P("M2", 2, 5), P("M2", 10, 5)]}, obstacles=[ob])
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, [("A", "M2", [(2, 5), (10, 5)])]))
    assert [(v.what_a, v.layer) for v in rep.spacing] == [("A", "M2")]


def test_open_pin_not_reached(tmp_path):
    d = make_design({"A": [P("M1", 2, 5), P("M1", 10, 5), P("M1", 10, 8, path="nets[0].pins[2]")]})
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, [("A", "M1", [(2, 5), (10, 5)])]))
    assert [o.net for o in rep.opens] == ["A"]
    assert "nets[0].pins[2]" in rep.opens[0].detail
    assert rep.shorts == rep.spacing == []


def test_unrouted_net_is_open_unless_failed(tmp_path):
    d = make_design({"A": [P("M1", 2, 5), P("M1", 10, 5)], "B": [P("M1", 2, 9), P("M1", 10, 9)]})
    path = write_gds(tmp_path / "a.gds", d, [("A", "M1", [(2, 5), (10, 5)])])
    rep = check_gds(d, path)
    assert [o.net for o in rep.opens] == ["B"]
    assert "no routed copper" in rep.opens[0].detail
    assert check_gds(d, path, failed_nets=["B"]).ok


def test_failed_net_pins_still_count_for_spacing(tmp_path):
    # B failed, but A's wire runs 0.1 from B's pin disc
    d = make_design({"A": [P("M1", 2, 5), P("M1", 10, 5)], "B": [P("M1", 6, 5.35), P("M1", 6, 9)]})
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, [("A", "M1", [(2, 5), (10, 5)])]),
                    failed_nets=["B"])
    assert rep.opens == []
    assert [(v.what_a, v.what_b) for v in rep.spacing] == [("A", "B")]
    assert rep.spacing[0].distance == pytest.approx(0.15, abs=1e-6)


def test_rect_pin_touched_by_wire(tmp_path):
    d = make_design(
        {"A": [Pin("M1", rect=(1, 4.5, 2, 5.5)), Pin("M1", rect=(10, 4, 11, 6))]}
    )
    # ends 0.05 short of the right pin box, but the round cap (0.1) reaches it
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, [("A", "M1", [(1.5, 5), (9.95, 5)])]))
    assert rep.ok, rep.summary()
    rep = check_gds(d, write_gds(tmp_path / "b.gds", d, [("A", "M1", [(1.5, 5), (9.85, 5)])]))
    assert [o.net for o in rep.opens] == ["A"]


def via_net_design(obstacles=()):
    return make_design({"A": [P("M1", 1, 1), P("M2", 5, 5)]}, obstacles=obstacles)


VIA_WIRES = [("A", "M1", [(1, 1), (3, 1)]), ("A", "M2", [(3, 1), (3, 5), (5, 5)])]


def test_via_connects_layers(tmp_path):
    d = via_net_design()
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, VIA_WIRES, vias=[("A", 0, 3, 1)]))
    assert rep.ok, rep.summary()
    # without the via, the overlapping wires on M1 and M2 do not connect
    rep = check_gds(d, write_gds(tmp_path / "b.gds", d, VIA_WIRES))
    assert [o.net for o in rep.opens] == ["A"]
    # a via somewhere else does not help
    rep = check_gds(d, write_gds(tmp_path / "c.gds", d, VIA_WIRES, vias=[("A", 0, 8, 8)]))
    assert [o.net for o in rep.opens] == ["A"]


def test_via_too_close_to_other_net_on_upper_layer(tmp_path):
    # B on M2 runs up x=3.3 to y=0.9: 0.15 - 0.1 = 0.05 from the via's right edge (x=3.15),
    # while A's M2 wire (cap centred on the via at (3, 1)) is 0.316 - 0.2 = 0.116 away.
    d = make_design(
        {"A": [P("M1", 1, 1), P("M2", 5, 5)], "B": [P("M2", 3.3, 0.2), P("M2", 3.3, 0.9)]}
    )
    wires = VIA_WIRES + [("B", "M2", [(3.3, 0.2), (3.3, 0.9)])]
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, wires, vias=[("A", 0, 3, 1)]))
    assert rep.shorts == [] and rep.opens == []
    assert [(v.what_a, v.what_b, v.layer) for v in rep.spacing] == [("A", "B", "M2")]
    assert rep.spacing[0].distance == pytest.approx(0.05, abs=1e-6)
    # the via's copper is what comes closest: without it, only the wire's 0.116 remains
    rep = check_gds(d, write_gds(tmp_path / "b.gds", d, wires))
    assert rep.spacing[0].distance == pytest.approx(math.hypot(0.3, 0.1) - W, abs=1e-6)


def test_via_is_metal_on_lower_layer_too(tmp_path):
    d = make_design({"A": [P("M1", 1, 1), P("M2", 5, 5)], "B": [P("M1", 3.35, 0), P("M1", 3.35, 3)]})
    wires = VIA_WIRES + [("B", "M1", [(3.35, 0), (3.35, 3)])]
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, wires, vias=[("A", 0, 3, 1)]))
    # via edge 3.15, B copper edge 3.25: 0.1 on M1 only (A's M1 wire ends at the via)
    assert [(v.what_a, v.what_b, v.layer) for v in rep.spacing] == [("A", "B", "M1")]
    assert rep.spacing[0].distance == pytest.approx(0.1, abs=1e-6)


def test_shape_outside_die(tmp_path):
    d = make_design({"A": [P("M1", 2, 5), P("M1", 19.5, 5)]})
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, [("A", "M1", [(2, 5), (25, 5)])]))
    assert [(o.net, o.layer) for o in rep.off_die] == [("A", "M1")]
    assert rep.off_die[0].bbox[2] == pytest.approx(25.1)
    # a round cap crossing the edge counts too
    rep = check_gds(d, write_gds(tmp_path / "b.gds", d, [("A", "M1", [(2, 5), (19.95, 5)])]))
    assert len(rep.off_die) == 1
    rep = check_gds(d, write_gds(tmp_path / "c.gds", d, [("A", "M1", [(2, 5), (19.9, 5)])]))
    assert rep.off_die == [] and rep.ok, rep.summary()


def test_shape_without_net_property(tmp_path):
    d, wires = two_parallel(1.0)
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, wires, prop=False))
    assert len(rep.unknown) == 2 and not rep.ok
    assert {u.kind for u in rep.unknown} == {"wire"}


def test_wider_wire_is_legal_and_unknown_net_is_malformed(tmp_path):
    d, wires = two_parallel(1.0)

    def extra(ly, top):
        s = top.shapes(ly.layer(10, 0)).insert(
            db.DPath([db.DPoint(2, 12), db.DPoint(8, 12)], 0.3, 0.15, 0.15, True))
        s.set_property(1, "A")
        s = top.shapes(ly.layer(20, 0)).insert(
            db.DPath([db.DPoint(2, 14), db.DPoint(8, 14)], W, W / 2, W / 2, True))
        s.set_property(1, "Z")

    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, wires, extra=extra))
    assert [m.what for m in rep.malformed] == ["net 'Z'"]  # a wider wire is legal copper
    assert rep.width == [] and rep.opens == [] and rep.shorts == [] and not rep.ok


def test_top_cell_is_the_single_top_cell_or_the_one_named(tmp_path):
    d, wires = two_parallel(1.0)
    path = write_gds(tmp_path / "a.gds", d, wires)
    other = Design(**{**d.__dict__, "name": "other"})
    rep = check_gds(other, path)  # any name: the layout's only top cell
    assert rep.ok and rep.cell == d.name, rep.summary()
    assert check_gds(other, path, cell=d.name).ok
    with pytest.raises(CheckError, match="--cell: .* no cell named 'nope'"):
        check_gds(d, path, cell="nope")


def test_check_result_geometry():
    d = make_design({"A": [P("M1", 1, 1), P("M2", 5, 5)], "B": [P("M2", 3.3, 0.2), P("M2", 3.3, 0.9)]})
    nets = {
        "A": {"M1": LineString([(1, 1), (3, 1)]).buffer(W / 2),
              "M2": LineString([(3, 1), (3, 5), (5, 5)])},  # a spine: width wire_width
        "B": {"M2": LineString([(3.3, 0.2), (3.3, 0.9)]).buffer(W / 2)},
    }
    rep = check_result_geometry(d, nets, vias={"A": [(0, (3, 1))]})
    assert rep.opens == [] and rep.shorts == []
    assert [(v.what_a, v.what_b, v.layer) for v in rep.spacing] == [("A", "B", "M2")]
    assert rep.spacing[0].distance == pytest.approx(0.05, abs=1e-3)  # buffer() polygonises
    rep = check_result_geometry(d, nets)
    assert [o.net for o in rep.opens] == ["A"]


# --------------------------------------------------------------------------- property test


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    offset_nm=st.integers(min_value=0, max_value=1000),
    angle=st.sampled_from(["h", "v", "d"]),
)
def test_parallel_wires_match_analytic_distance(tmp_path, offset_nm, angle):
    off = offset_nm / 1000.0
    if angle == "h":
        a = [(2.0, 5.0), (10.0, 5.0)]
        b = [(2.0, 5.0 + off), (10.0, 5.0 + off)]
        centre = off
    elif angle == "v":
        a = [(5.0, 2.0), (5.0, 10.0)]
        b = [(5.0 + off, 2.0), (5.0 + off, 10.0)]
        centre = off
    else:  # 45 degrees, B shifted in x: perpendicular distance off / sqrt(2)
        a = [(2.0, 2.0), (10.0, 10.0)]
        b = [(2.0 + off, 2.0), (10.0 + off, 10.0)]
        centre = off / math.sqrt(2)
    gap = centre - W
    assume(abs(gap - (S - TOL)) > 1e-6 and abs(gap) > 1e-6)
    d = make_design({"A": [P("M1", *a[0]), P("M1", *a[1])], "B": [P("M1", *b[0]), P("M1", *b[1])]})
    rep = check_gds(d, write_gds(tmp_path / f"p{angle}{offset_nm}.gds", d,
                                 [("A", "M1", a), ("B", "M1", b)]))
    assert rep.opens == [] and rep.off_die == []
    if gap < 0:
        assert len(rep.shorts) == 1 and rep.spacing == []
    elif gap < S - TOL:
        assert rep.shorts == [] and len(rep.spacing) == 1
        assert rep.spacing[0].distance == pytest.approx(gap, abs=1e-6)
    else:
        assert rep.ok, rep.summary()


# --------------------------------------------------------------------------- scale


def test_thousand_nets_clean(tmp_path):
    # 1000 two-pin nets: 40 rows x 25 columns of L-shaped routes with vias, all clean
    nets, wires, vias = {}, [], []
    k = 0
    for r in range(40):
        for c in range(25):
            x, y = 1.0 + c * 4.0, 1.0 + r * 2.5
            name = f"n{k}"
            k += 1
            nets[name] = [P("M1", x, y), P("M2", x + 3.0, y + 1.5)]
            wires.append((name, "M1", [(x, y), (x + 1.0, y), (x + 2.0, y), (x + 3.0, y)]))
            wires.append((name, "M2", [(x + 3.0, y), (x + 3.0, y + 0.5), (x + 3.0, y + 1.5)]))
            vias.append((name, 0, x + 3.0, y))
    d = make_design(nets, die=(0.0, 0.0, 102.0, 102.0))
    path = write_gds(tmp_path / "big.gds", d, wires, vias)
    rep = check_gds(d, path)
    assert rep.ok, rep.summary()


def test_wire_in_placed_subcell_is_read_transformed(tmp_path):
    # B's wire lives in a child cell placed at (0, 0.35): copper 0.15 from A's (violation)
    d = make_design({"A": [P("M1", 2, 5), P("M1", 10, 5)], "B": [P("M1", 2, 5.35), P("M1", 10, 5.35)]})

    def extra(ly, top):
        child = ly.create_cell("child")
        s = child.shapes(ly.layer(10, 0)).insert(
            db.DPath([db.DPoint(2, 5), db.DPoint(10, 5)], W, W / 2, W / 2, True))
        s.set_property(1, "B")
        top.insert(db.DCellInstArray(child.cell_index(), db.DTrans(db.DVector(0, 0.35))))

    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, [("A", "M1", [(2, 5), (10, 5)])], extra=extra))
    assert rep.opens == []
    assert [(v.what_a, v.what_b) for v in rep.spacing] == [("A", "B")]
    assert rep.spacing[0].distance == pytest.approx(0.15, abs=1e-6)
