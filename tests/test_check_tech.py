"""The independent checker reads the per-layer technology model (issue 11): per-layer width
and spacing, spacing tables by the width of the wider shape, rectangular off-centre vias
drawn as bottom metal + cut + top metal, via enclosure and cut spacing, on GDS written by
hand with klayout.db and on DEF + LEF written by hand and read by KLayout's LEF/DEF reader.

Every seeded layout differs from the clean one in one thing, and the checker must find that
violation and nothing else."""

from __future__ import annotations

import klayout.db as db
import numpy as np
import pytest
from shapely.geometry import box

from era_route.check import CheckReport, check_def, check_gds
from era_route.model import (Design, GridSpec, Layer, Net, Obstacle, Pin, Rules, SpacingTable,
                             ViaDef)
from era_route.tech import Tech

W1, S1 = 0.2, 0.2  # M1: narrow
W2, S2 = 0.4, 0.3  # M2: wider, more spacing; shapes 1 um wide or more need 0.6
WIDE = 0.6
CUT_SPACING = 0.5
BOTTOM = (-0.1, -0.3, 0.1, 0.5)  # on M1, off-centre upwards
CUT = (-0.1, -0.1, 0.1, 0.1)
TOP = (-0.3, -0.2, 0.5, 0.2)  # on M2, off-centre to the right

KINDS = ("shorts", "spacing", "opens", "off_die", "width", "enclosure", "cut_spacing", "unknown",
         "malformed")


def kinds(rep: CheckReport) -> dict[str, int]:
    return {k: len(getattr(rep, k)) for k in KINDS if getattr(rep, k)}


def P(layer, x, y):
    return Pin(layer=layer, at=(x, y))


# The base layout (die 20 x 20):
#   A: M1 pin (1, 2) - M1 wire to a via at (5, 2) - M2 wire up to its M2 pin (5, 8)
#   B: M1 wire at y = 2.4, 0.2 from A's M1 wire (M1's spacing, less than M2's)
#   C: M2 wire at x = 5.7, 0.3 from A's M2 wire (M2's spacing)
#   D: M2 wire 0.6 from a 2 um wide obstacle (the table's spacing for wide shapes)
#   E: M2 wire 0.35 from a 0.45 um wide obstacle (row 0 of the table: 0.3)
#   F: two vias whose cuts are 0.5 apart (the cut spacing)
BASE_NETS = {
    "A": [P("M1", 1, 2), P("M2", 5, 8)],
    "B": [P("M1", 1, 2.4), P("M1", 4, 2.4)],
    "C": [P("M2", 5.7, 3), P("M2", 5.7, 8)],
    "D": [P("M2", 7.2, 3), P("M2", 7.2, 8)],
    "E": [P("M2", 12.2, 3), P("M2", 12.2, 8)],
    "F": [P("M1", 10, 12), P("M2", 13, 16)],
}
OBSTACLES = [(box(8, 3, 10, 8), "M2"), (box(11.2, 3, 11.65, 8), "M2")]


def base_wires():
    """(net, layer, points, width or None for the layer's)."""
    return [
        ("A", "M1", [(1, 2), (5, 2)], None),
        ("A", "M2", [(5, 2), (5, 8)], None),
        ("B", "M1", [(1, 2.4), (4, 2.4)], None),
        ("C", "M2", [(5.7, 3), (5.7, 8)], None),
        ("D", "M2", [(7.2, 3), (7.2, 8)], None),
        ("E", "M2", [(12.2, 3), (12.2, 8)], None),
        ("F", "M1", [(10, 12), (13, 12)], None),
        ("F", "M2", [(13, 12), (13, 16)], None),
    ]


def base_vias():
    """(net, pair, x, y)."""
    return [("A", 0, 5, 2), ("F", 0, 13, 12), ("F", 0, 13.7, 12)]


def make_design(nets=None, obstacles=None, name="tech") -> Design:
    nets = BASE_NETS if nets is None else nets
    obstacles = OBSTACLES if obstacles is None else obstacles
    table = SpacingTable(lengths=(0.0,), widths=(0.0, 1.0), spacings=((S2,), (WIDE,)))
    return Design(
        name=name,
        units="um",
        die=(0.0, 0.0, 20.0, 20.0),
        grid=GridSpec(pitch=0.1, origin=(0.0, 0.0)),
        rules=Rules(wire_width=W1, spacing=S1, via_cost=1.0),
        layers=(Layer("M1", (10, 0), width=W1, spacing=S1, direction="horizontal"),
                Layer("M2", (20, 0), width=W2, spacing=S2, direction="vertical", spacing_table=table)),
        vias=(ViaDef("V12", (15, 0), 0.4, "M1", "M2", bottom=BOTTOM, cut=CUT, top=TOP,
                     cut_spacing=CUT_SPACING),),
        obstacles=tuple(Obstacle(p, l, f"obstacles[{k}]") for k, (p, l) in enumerate(obstacles)),
        nets=tuple(Net(n, tuple(pins), path=f"nets[{i}]") for i, (n, pins) in enumerate(nets.items())),
    )


def write_gds(path, design: Design, wires=None, vias=None, skip=(), extra=None):
    """The GDS convention of issue 11: wires round-ended paths of the layer's width on (L, D);
    a via its bottom metal box on the lower (L, D), its top metal box on the upper (L, D) and
    its cut box on the via's gds, all with property 1 = net; point pins a square of the
    layer's width on (L, D+1). `skip`: parts of vias to leave out, as (via index, "bottom" |
    "cut" | "top")."""
    tech = Tech.of(design)
    wires = base_wires() if wires is None else wires
    vias = base_vias() if vias is None else vias
    ly = db.Layout()
    ly.dbu = 0.001
    top = ly.create_cell(design.name)
    lay = {l.name: l for l in design.layers}

    def put(gds, shape, net):
        s = top.shapes(ly.layer(gds[0], gds[1])).insert(shape)
        s.set_property(1, net)

    top.shapes(ly.layer(0, 0)).insert(db.DBox(*design.die))
    for net, lname, pts, w in wires:
        w = tech.layers[design.layer_index(lname)].width if w is None else w
        put(lay[lname].gds, db.DPath([db.DPoint(x, y) for x, y in pts], w, w / 2, w / 2, True), net)
    for k, (net, pair, x, y) in enumerate(vias):
        v = tech.via(pair)
        for part, rect, gds in (("bottom", v.bottom, design.layers[v.lower].gds), ("cut", v.cut, v.gds),
                                ("top", v.top, design.layers[v.upper].gds)):
            if (k, part) not in skip:
                put(gds, db.DBox(rect[0] + x, rect[1] + y, rect[2] + x, rect[3] + y), net)
    for net in design.nets:
        for pin in net.pins:
            L, D = lay[pin.layer].gds
            w = tech.layers[design.layer_index(pin.layer)].width
            x, y = pin.at
            put((L, D + 1), db.DBox(x - w / 2, y - w / 2, x + w / 2, y + w / 2), net.name)
    for ob in design.obstacles:
        L, D = lay[ob.layer].gds
        top.shapes(ly.layer(L, D + 2)).insert(
            db.DPolygon([db.DPoint(x, y) for x, y in ob.polygon.exterior.coords[:-1]]))
    if extra:
        extra(ly, top, put)
    ly.write(str(path))
    return path


def wires_with(net, layer, pts, width=None, replace=True):
    """The base wires with `net`'s wire on `layer` replaced by (or joined by) another."""
    out = [w for w in base_wires() if not (replace and w[0] == net and w[1] == layer)]
    return out + [(net, layer, pts, width)]


# --------------------------------------------------------------------------- GDS


def test_tech_model_is_what_the_tests_assume():
    t = Tech.of(make_design())
    assert [ly.width for ly in t.layers] == [W1, W2]
    assert t.via(0).bottom == BOTTOM and t.via(0).top == TOP and t.via(0).cut_spacing == CUT_SPACING


def test_clean_layout(tmp_path):
    d = make_design()
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d))
    assert rep.ok, rep.summary()
    assert rep.stats["cuts"] == 3
    assert "0 enclosure" in rep.summary() and "0 cut-spacing" in rep.summary()


def test_short(tmp_path):
    d = make_design({**BASE_NETS, "B": [P("M1", 1, 2.15), P("M1", 4, 2.15)]})
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, wires_with("B", "M1", [(1, 2.15), (4, 2.15)])))
    assert kinds(rep) == {"shorts": 1}, rep.summary()
    assert rep.shorts[0][:3] == ("A", "B", "M1")


def test_spacing_by_the_layers_own_rule(tmp_path):
    # C 0.25 from A's M2 wire: fine by M1's (and rules.spacing's) 0.2, a violation of M2's 0.3
    d = make_design({**BASE_NETS, "C": [P("M2", 5.65, 3), P("M2", 5.65, 8)]})
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, wires_with("C", "M2", [(5.65, 3), (5.65, 8)])))
    assert kinds(rep) == {"spacing": 1}, rep.summary()
    v = rep.spacing[0]
    assert (v.what_a, v.what_b, v.layer) == ("A", "C", "M2")
    assert v.distance == pytest.approx(0.25, abs=1e-6) and v.required == S2


def test_m1_spacing_between_the_rules(tmp_path):
    # B 0.15 from A on M1: a violation of M1's 0.2
    d = make_design({**BASE_NETS, "B": [P("M1", 1, 2.35), P("M1", 4, 2.35)]})
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, wires_with("B", "M1", [(1, 2.35), (4, 2.35)])))
    assert kinds(rep) == {"spacing": 1}, rep.summary()
    v = rep.spacing[0]
    assert (v.what_a, v.what_b, v.layer, v.required) == ("A", "B", "M1", S1)
    assert v.distance == pytest.approx(0.15, abs=1e-6)


def test_spacing_by_table_for_a_wide_obstacle(tmp_path):
    # D 0.45 from the 2 um wide obstacle: more than M2's 0.3, less than the table's 0.6
    d = make_design({**BASE_NETS, "D": [P("M2", 7.35, 3), P("M2", 7.35, 8)]})
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, wires_with("D", "M2", [(7.35, 3), (7.35, 8)])))
    assert kinds(rep) == {"spacing": 1}, rep.summary()
    v = rep.spacing[0]
    assert (v.what_a, v.what_b, v.layer) == ("D", "<obstacle obstacles[0]>", "M2")
    assert v.distance == pytest.approx(0.45, abs=1e-6) and v.required == WIDE


def test_spacing_by_table_between_wide_copper_and_a_wire(tmp_path):
    # a 1 um wide box of D's (a patch on its wire) 0.45 from C's wire: the table's 0.6
    d = make_design()

    def extra(ly, top, put):
        put((20, 0), db.DBox(6.35, 5, 7.35, 6.2), "D")  # overlaps D's wire (7.0 ... 7.4)

    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, extra=extra))
    assert kinds(rep) == {"spacing": 1}, rep.summary()
    v = rep.spacing[0]
    assert (v.what_a, v.what_b, v.layer, v.required) == ("C", "D", "M2", WIDE)
    assert v.distance == pytest.approx(6.35 - 5.9, abs=1e-6)


def test_width_below_the_layers_width(tmp_path):
    # a 0.3 um wire on M2 is too narrow there (0.4), though wider than M1's 0.2
    d = make_design()
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, wires_with("C", "M2", [(5.7, 3), (5.7, 8)], 0.3)))
    assert kinds(rep) == {"width": 1}, rep.summary()
    assert (rep.width[0].net, rep.width[0].layer, rep.width[0].required) == ("C", "M2", W2)
    assert rep.width[0].width == pytest.approx(0.3)


@pytest.mark.parametrize("engine", ["native", "klayout"])
def test_narrow_box_on_a_layer(tmp_path, engine):
    """A box narrower than the layer's width is judged on its net's merged copper: inside
    the net's wire it is as wide as the wire; poking out of the wire's end by a narrow
    tab, it is a violation there, as is a narrow box of the net standing alone."""
    from era_route.drc import klayout_check_gds
    check = check_gds if engine == "native" else klayout_check_gds
    d = make_design()
    cases = [(db.DBox(5.55, 5, 5.85, 5.5), None),  # 0.3 wide, inside C's wire: clean
             (db.DBox(5.55, 7.5, 5.85, 8.6), 0.3),  # out of the end of C's wire: a 0.3 um tab
             (db.DBox(5.55, 8.7, 5.85, 9.2), 0.3)]  # standing alone
    for k, (bx, got) in enumerate(cases):
        def extra(ly, top, put, bx=bx):
            put((20, 0), bx, "C")

        rep = check(d, write_gds(tmp_path / f"a{k}.gds", d, extra=extra))
        if got is None:
            assert kinds(rep) == {}, (k, rep.summary())
        else:
            assert kinds(rep).get("width") == 1, (k, rep.summary())
            assert rep.width[0].width == pytest.approx(got) and rep.width[0].layer == "M2"


def test_via_missing_its_bottom_metal_is_an_enclosure_violation(tmp_path):
    # A's M1 wire ends at the via with a 0.1 cap: it touches the cut (still connected) but
    # does not cover its corners
    d = make_design()
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, skip={(0, "bottom")}))
    assert kinds(rep) == {"enclosure": 1}, rep.summary()
    e = rep.enclosure[0]
    assert (e.net, e.via, e.layer) == ("A", "V12", "M1") and e.location == pytest.approx((5, 2))
    assert rep.per_net() == {"A": 1} and "enclosure" in rep.summary()


def test_via_missing_its_top_metal_is_enclosed_by_the_wire(tmp_path):
    # A's M2 wire (0.4 wide, round end on the via) covers the 0.2 cut: legal
    d = make_design()
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, skip={(0, "top")}))
    assert rep.ok, rep.summary()


def test_cut_alone_is_not_enclosed(tmp_path):
    d = make_design()
    vias = base_vias() + [("E", 0, 15, 5)]
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, vias=vias, skip={(3, "bottom"), (3, "top")}))
    assert kinds(rep) == {"enclosure": 2}, rep.summary()
    assert {(e.net, e.layer) for e in rep.enclosure} == {("E", "M1"), ("E", "M2")}


def test_metal_without_cut_does_not_connect(tmp_path):
    d = make_design()
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, skip={(0, "cut")}))
    assert kinds(rep) == {"opens": 1} and rep.opens[0].net == "A", rep.summary()


def test_cut_spacing(tmp_path):
    d = make_design()
    vias = [("A", 0, 5, 2), ("F", 0, 13, 12), ("F", 0, 13.6, 12)]  # cuts 0.4 apart
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, vias=vias))
    assert kinds(rep) == {"cut_spacing": 1}, rep.summary()
    c = rep.cut_spacing[0]
    assert (c.net_a, c.net_b, c.via, c.required) == ("F", "F", "V12", CUT_SPACING)
    assert c.distance == pytest.approx(0.4, abs=1e-6)
    assert rep.per_net() == {"F": 1}


def test_off_centre_top_metal_is_where_the_via_says(tmp_path):
    # G runs up beside A's via: 0.25 from the top metal's right edge (x = 5.5), which a
    # centred via (to x = 5.2) would keep 0.55 away. Without C, which would be in the way.
    nets = {k: v for k, v in BASE_NETS.items() if k != "C"}
    nets["G"] = [P("M2", 5.95, 1), P("M2", 5.95, 2.6)]
    d = make_design(nets)
    wires = [w for w in base_wires() if w[0] != "C"] + [("G", "M2", [(5.95, 1), (5.95, 2.6)], None)]
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, wires=wires))
    assert kinds(rep) == {"spacing": 1}, rep.summary()
    v = rep.spacing[0]
    assert (v.what_a, v.what_b, v.layer) == ("A", "G", "M2")
    assert v.distance == pytest.approx(0.25, abs=1e-6)
    # 0.3 away it is clean
    nets["G"] = [P("M2", 6.0, 1), P("M2", 6.0, 2.6)]
    d = make_design(nets)
    wires[-1] = ("G", "M2", [(6.0, 1), (6.0, 2.6)], None)
    assert check_gds(d, write_gds(tmp_path / "b.gds", d, wires=wires)).ok


def test_open(tmp_path):
    d = make_design()
    wires = [w for w in base_wires() if not (w[0] == "A" and w[1] == "M2")]
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, wires=wires))
    assert kinds(rep) == {"opens": 1} and rep.opens[0].net == "A", rep.summary()


def test_cut_on_another_nets_metal_is_a_short(tmp_path):
    # a cut of B's, alone, in the middle of A's M2 wire (and over A's M1 wire)
    d = make_design()
    vias = base_vias() + [("B", 0, 5, 5)]
    rep = check_gds(d, write_gds(tmp_path / "a.gds", d, vias=vias, skip={(3, "bottom"), (3, "top")}))
    assert ("A", "B", "M2") in {s[:3] for s in rep.shorts}, rep.summary()
    assert ("B", "M1") in {(e.net, e.layer) for e in rep.enclosure}


# --------------------------------------------------------------------------- DEF

LEF = """VERSION 5.8 ;
BUSBITCHARS "[]" ;
DIVIDERCHAR "/" ;
UNITS
  DATABASE MICRONS 1000 ;
END UNITS
LAYER M1
  TYPE ROUTING ;
  DIRECTION HORIZONTAL ;
  PITCH 0.5 ;
  WIDTH {w1} ;
  SPACING 0.2 ;
END M1
LAYER V1
  TYPE CUT ;
  SPACING 0.5 ;
END V1
LAYER M2
  TYPE ROUTING ;
  DIRECTION VERTICAL ;
  PITCH 0.8 ;
  WIDTH {w2} ;
  SPACINGTABLE
    PARALLELRUNLENGTH 0.0
    WIDTH 0.0 0.3
    WIDTH 1.0 0.6 ;
END M2
VIA V12 DEFAULT
  LAYER M1 ;
    RECT -0.1 -0.3 0.1 0.5 ;
  LAYER V1 ;
    RECT -0.1 -0.1 0.1 0.1 ;
{top}END V12
END LIBRARY
"""
LEF_TOP = "  LAYER M2 ;\n    RECT -0.3 -0.2 0.5 0.2 ;\n"

# names: the design spells `a` with DEF escapes (as the LEF/DEF importer keeps them), `b`
# without (as a design file would); the DEF escapes both
DEF_NETS = {
    "a\\[0\\]": [P("M1", 1, 2), P("M2", 5, 8)],
    "b[1]": [P("M1", 1, 2.4), P("M1", 4, 2.4)],
    "c": [P("M2", 5.7, 3), P("M2", 5.7, 8)],
    "f": [P("M1", 10, 12), P("M2", 13, 16)],
}
DEF_ROUTES = {
    "a\\[0\\]": "+ ROUTED M1 ( 1000 2000 ) ( 5000 * ) V12\n      NEW M2 ( 5000 2000 ) ( * 8000 )",
    "b\\[1\\]": "+ ROUTED M1 ( 1000 2400 ) ( 4000 * )",
    "c": "+ ROUTED M2 ( 5700 3000 ) ( * 8000 )",
    "f": "+ ROUTED M1 ( 10000 12000 ) ( 13700 * ) V12\n      NEW M1 ( 13000 12000 ) V12"
         "\n      NEW M2 ( 13000 12000 ) ( * 16000 )",
}


def write_def(tmp_path, routes=None, w1=0.2, w2=0.4, top=LEF_TOP, name="t"):
    routes = DEF_ROUTES if routes is None else routes
    lef = tmp_path / f"{name}.lef"
    lef.write_text(LEF.format(w1=w1, w2=w2, top=top))
    body = "".join(f"  - {n}\n    {r} ;\n" for n, r in routes.items())
    d = tmp_path / f"{name}.def"
    d.write_text('VERSION 5.8 ;\nDIVIDERCHAR "/" ;\nBUSBITCHARS "[]" ;\nDESIGN tech ;\n'
                 "UNITS DISTANCE MICRONS 1000 ;\nDIEAREA ( 0 0 ) ( 20000 20000 ) ;\n"
                 f"NETS {len(routes)} ;\n{body}END NETS\nEND DESIGN\n")
    return d, lef


def def_design(nets=None):
    return make_design(DEF_NETS if nets is None else nets, obstacles=[])


def test_def_clean_with_escaped_names(tmp_path):
    d, lef = write_def(tmp_path)
    rep = check_def(def_design(), d, [lef])
    assert rep.ok, rep.summary()
    assert rep.stats["cuts"] == 3


def test_def_names_match_both_ways(tmp_path):
    # the DEF spells `b[1]` unescaped and the design escapes it; `a` the other way round
    routes = dict(DEF_ROUTES)
    routes["b[1]"] = routes.pop("b\\[1\\]")
    nets = dict(DEF_NETS)
    nets["b\\[1\\]"] = nets.pop("b[1]")
    d, lef = write_def(tmp_path, routes)
    rep = check_def(def_design(nets), d, [lef])
    assert rep.ok, rep.summary()


def test_def_unknown_net_is_still_reported(tmp_path):
    routes = dict(DEF_ROUTES)
    routes["zz\\[9\\]"] = "+ ROUTED M1 ( 15000 5000 ) ( 17000 * )"
    d, lef = write_def(tmp_path, routes)
    rep = check_def(def_design(), d, [lef])
    assert [m.what for m in rep.malformed] == ["net 'zz[9]'"], rep.summary()


def test_def_spacing_by_the_layers_own_rule(tmp_path):
    routes = dict(DEF_ROUTES, c="+ ROUTED M2 ( 5650 3000 ) ( * 8000 )")
    nets = dict(DEF_NETS, c=[P("M2", 5.65, 3), P("M2", 5.65, 8)])
    d, lef = write_def(tmp_path, routes)
    rep = check_def(def_design(nets), d, [lef])
    assert kinds(rep) == {"spacing": 1}, rep.summary()
    v = rep.spacing[0]
    assert (v.what_a, v.what_b, v.layer, v.required) == ("a\\[0\\]", "c", "M2", S2)
    assert v.distance == pytest.approx(0.25, abs=1e-6)


def test_def_width_from_the_lef_per_layer(tmp_path):
    # the LEF's M2 is narrower than the design's: M2 wires too narrow, M1 ones fine
    d, lef = write_def(tmp_path, w2=0.3)
    rep = check_def(def_design(), d, [lef])
    assert set(kinds(rep)) == {"width"}, rep.summary()
    assert {v.layer for v in rep.width} == {"M2"} and {v.net for v in rep.width} == {"a\\[0\\]", "c", "f"}
    assert all(v.width == pytest.approx(0.3) and v.required == W2 for v in rep.width)


def test_def_via_whose_top_metal_misses_the_cut_is_an_enclosure_violation(tmp_path):
    # the LEF's V12 has an M2 rectangle covering only the top of its cut; `c`'s M2 wire only
    # touches the cut from above
    routes = {"a\\[0\\]": DEF_ROUTES["a\\[0\\]"],
              "c": "+ ROUTED M1 ( 3000 10000 ) ( 5000 * ) V12\n      NEW M2 ( 5000 10300 ) ( * 14000 )"}
    nets = {"a\\[0\\]": DEF_NETS["a\\[0\\]"], "c": [P("M1", 3, 10), P("M2", 5, 14)]}
    d, lef = write_def(tmp_path, routes, top="  LAYER M2 ;\n    RECT -0.3 0.05 0.5 0.2 ;\n")
    rep = check_def(def_design(nets), d, [lef])
    # (that metal is 0.15 um of M2, narrower than the layer's 0.4 um where it leaves the M2
    # wire: beside `a[0]`'s wire and all of it at `c`'s, which no M2 wire touches)
    assert kinds(rep) == {"enclosure": 1, "width": 2}, rep.summary()
    assert rep.enclosure[0][:3] == ("c", "V12", "M2")
    assert sorted(v.net for v in rep.width) == ["a\\[0\\]", "c"]
    assert all(v.layer == "M2" and v.width == pytest.approx(0.15) for v in rep.width)
    # with the via's top metal it is clean
    d, lef = write_def(tmp_path, routes, name="u")
    assert check_def(def_design(nets), d, [lef]).ok


def test_def_cut_spacing(tmp_path):
    routes = dict(DEF_ROUTES)
    routes["f"] = routes["f"].replace("13700 * ) V12", "13600 * ) V12")
    d, lef = write_def(tmp_path, routes)
    rep = check_def(def_design(), d, [lef])
    assert kinds(rep) == {"cut_spacing": 1}, rep.summary()
    assert rep.cut_spacing[0].distance == pytest.approx(0.4, abs=1e-6)


def test_def_off_centre_via_metal(tmp_path):
    # `c` on M2 0.25 right of the via's top metal at (5.5, 1.8 .. 2.2)
    routes = dict(DEF_ROUTES, c="+ ROUTED M2 ( 5950 1000 ) ( * 2600 )")
    nets = dict(DEF_NETS, c=[P("M2", 5.95, 1), P("M2", 5.95, 2.6)])
    d, lef = write_def(tmp_path, routes)
    rep = check_def(def_design(nets), d, [lef])
    assert kinds(rep) == {"spacing": 1}, rep.summary()
    assert rep.spacing[0].distance == pytest.approx(0.25, abs=1e-6)


def test_check_result_geometry_draws_the_whole_via():
    # a via given by its centre is its bottom metal, cut and top metal: G's wire 0.25 from
    # the off-centre top metal is a violation, and the cut joins A's two layers
    from shapely.geometry import LineString

    from era_route.check import check_result_geometry

    nets = {k: v for k, v in BASE_NETS.items() if k == "A"}
    nets["G"] = [P("M2", 5.95, 1), P("M2", 5.95, 2.6)]
    d = make_design(nets, obstacles=[])
    copper = {"A": {"M1": LineString([(1, 2), (5, 2)]), "M2": LineString([(5, 2), (5, 8)])},
              "G": {"M2": LineString([(5.95, 1), (5.95, 2.6)])}}
    rep = check_result_geometry(d, copper, vias={"A": [(0, (5, 2))]})
    assert kinds(rep) == {"spacing": 1}, rep.summary()
    assert rep.spacing[0].distance == pytest.approx(0.25, abs=1e-6)
    rep = check_result_geometry(d, copper)
    assert kinds(rep) == {"opens": 1}, rep.summary()


def test_def_via_stack_takes_the_net_through_its_vias(tmp_path):
    """A stack M1-M2, M2-M3, M3-M4 from a pin on M1 to a wire on M4: the middle via touches
    only the other vias' metal, and still belongs to the net (not a via without a net, and
    no open)."""
    names = ["M1", "M2", "M3", "M4"]
    lef = ['VERSION 5.8 ;\nBUSBITCHARS "[]" ;\nDIVIDERCHAR "/" ;\nUNITS\n  DATABASE MICRONS 1000 ;\nEND UNITS\n']
    for k, n in enumerate(names):
        if k:
            lef.append(f"LAYER V{k}\n  TYPE CUT ;\nEND V{k}\n")
        lef.append(f"LAYER {n}\n  TYPE ROUTING ;\n  DIRECTION HORIZONTAL ;\n  PITCH 1 ;\n  WIDTH 0.2 ;\n"
                   f"  SPACING 0.2 ;\nEND {n}\n")
    for k in range(1, 4):
        lef.append(f"VIA V{k} DEFAULT\n  LAYER {names[k - 1]} ;\n    RECT -0.15 -0.15 0.15 0.15 ;\n"
                   f"  LAYER V{k} ;\n    RECT -0.1 -0.1 0.1 0.1 ;\n  LAYER {names[k]} ;\n"
                   f"    RECT -0.15 -0.15 0.15 0.15 ;\nEND V{k}\n")
    (tmp_path / "s.lef").write_text("".join(lef) + "END LIBRARY\n")
    (tmp_path / "s.def").write_text(
        'VERSION 5.8 ;\nDIVIDERCHAR "/" ;\nBUSBITCHARS "[]" ;\nDESIGN stack ;\n'
        "UNITS DISTANCE MICRONS 1000 ;\nDIEAREA ( 0 0 ) ( 10000 10000 ) ;\nNETS 1 ;\n"
        "  - n\\[0\\]\n    + ROUTED M4 ( 8000 2000 ) ( 2000 * ) V3\n"
        "      NEW M3 ( 2000 2000 ) V2\n      NEW M2 ( 2000 2000 ) V1 ;\nEND NETS\nEND DESIGN\n")
    design = Design(
        name="stack", units="um", die=(0.0, 0.0, 10.0, 10.0), grid=GridSpec(pitch=0.5, origin=(0.0, 0.0)),
        rules=Rules(wire_width=0.2, spacing=0.2, via_cost=1.0),
        layers=tuple(Layer(n, (10 * (k + 1), 0)) for k, n in enumerate(names)),
        vias=tuple(ViaDef(f"V{k}", (10 * k + 5, 0), 0.3, names[k - 1], names[k],
                          cut=(-0.1, -0.1, 0.1, 0.1)) for k in range(1, 4)),
        obstacles=(),
        nets=(Net("n[0]", (P("M1", 2, 2), P("M4", 8, 2)), path="nets[0]"),),
    )
    rep = check_def(design, tmp_path / "s.def", [tmp_path / "s.lef"])
    assert rep.ok, rep.summary()
    assert rep.stats["cuts"] == 3


# --------------------------------------------------------------------------- local width


def _wide_cells_reference(inside: np.ndarray, n: int) -> np.ndarray:
    """Cells of a raster covered by some n x n block of cells all inside: the shape's part
    where a square n cells wide fits (slow, obvious)."""
    rows, cols = inside.shape
    out = np.zeros_like(inside)
    for i in range(rows - n + 1):
        for j in range(cols - n + 1):
            if inside[i:i + n, j:j + n].all():
                out[i:i + n, j:j + n] = True
    return out


@pytest.mark.parametrize("seed", range(12))
def test_wide_part_matches_a_raster_reference(seed):
    """`_wide_part` (the width of a polygon for spacing tables) against squares fitted on a
    raster, for unions of random boxes on a 0.1 um grid: a cell centre is in the wide part
    exactly where a w x w square inside the shape covers it."""
    import random

    import shapely
    from shapely.geometry import Point as SPoint

    from era_route.check import _wide_part

    rng = random.Random(seed)
    g, n = 0.1, rng.choice([5, 10, 15])  # grid, square side in cells
    parts = []
    for _ in range(rng.randint(2, 5)):
        x, y = rng.randint(0, 25), rng.randint(0, 25)
        parts.append(box(x * g, y * g, (x + rng.randint(2, 20)) * g, (y + rng.randint(2, 20)) * g))
    shape = shapely.union_all(parts)
    cells = 50
    centres = [[SPoint((j + 0.5) * g, (i + 0.5) * g) for j in range(cells)] for i in range(cells)]
    inside = np.array([[shape.contains(p) for p in row] for row in centres])
    want = _wide_cells_reference(inside, n)
    polys = list(getattr(shape, "geoms", [shape]))
    wide = shapely.union_all(list(_wide_part(np.array(polys, dtype=object), n * g)))
    got = np.array([[wide.contains(p) for p in row] for row in centres])
    assert (got == want).all(), (seed, n, np.argwhere(got != want)[:5])
