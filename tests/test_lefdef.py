"""LEF/DEF import (era_route.lefdef) and the routed DEF (outputs.def_routed).

The fixture in tests/data/lefdef/ is the project's own (three narrow metals and a wide
fourth with per-layer rules and spacing tables, a rectangular off-centre via, a VIARULE
GENERATE for the pair with no fixed via, two cells with OBS, a two-PORT pin and a pin on
two layers, IO pins (one on the top metal), a power net, a single-terminal net, a REGIONS
section); it runs in every test run. The designs of ../shared/designs-real run when that
directory is present (Watchdog routed; gcd and ispd18_test1 imported only).
"""

from __future__ import annotations

import re
from pathlib import Path

import klayout.db as db
import pytest

import era_route as er
from era_route.errors import DesignError
from era_route.lefdef import ImportedDesign, load_def, parse_def, parse_lef_tech, unescape
from era_route.model import SpacingTable
from era_route.outputs.def_routed import routed_def_text
from era_route.result import NetResult, RoutingResult, Via, Wire
from era_route.tech import Tech

DATA = Path(__file__).parent / "data" / "lefdef"
DEF = DATA / "fixture.def"
LEFS = [DATA / "tech.lef", DATA / "cells.lef"]
REAL = Path(__file__).resolve().parents[2] / "shared" / "designs-real"


@pytest.fixture(scope="module")
def fixture_design() -> ImportedDesign:
    return load_def(DEF, LEFS)


@pytest.fixture(scope="module")
def fixture_routed(fixture_design, tmp_path_factory):
    result = er.route(fixture_design)
    out = tmp_path_factory.mktemp("lefdef")
    written = er.write_all(result, out, ["gds", "def", "json"])
    return result, written


def _pins(design, net):
    return {p.path.split("/", 1)[1]: p for p in next(n for n in design.nets if n.name == net).pins}


def test_lef_tech_layers_spacing_and_vias():
    tech = parse_lef_tech([(p.name, p.read_text()) for p in LEFS])
    routing = {ly.name: ly for ly in tech.layers if ly.type == "ROUTING"}
    assert list(routing) == ["M1", "M2", "M3", "M4"]
    assert routing["M2"].spacing == pytest.approx(0.16)  # SPACINGTABLE first entry
    assert routing["M2"].spacing_table == ((0.0, 1.0), (0.0, 0.5), ((0.16, 0.2), (0.2, 0.3)))
    assert routing["M3"].spacing == pytest.approx(0.16)  # the ENDOFLINE rule is not the minimum
    assert routing["M3"].spacing_table is None
    assert routing["M4"].width == pytest.approx(0.8) and routing["M4"].spacing == pytest.approx(0.8)
    assert routing["M4"].spacing_table == ((0.0, 1.0, 2.0), (0.0, 1.5), ((0.8, 0.8, 0.9), (0.8, 1.0, 1.2)))
    assert [v.name for v in tech.vias] == ["V12", "V12_THIN", "V12_BIG", "V23"]  # macros are not vias
    v12 = tech.vias[0]
    assert [lay for lay, _ in v12.rects] == ["M1", "V1", "M2", "M2"]  # two M2 rectangles
    (rule,) = tech.rules
    assert (rule.name, rule.default, rule.cut_layer, rule.cut) == ("V34GEN", True, "V3", (-0.2, -0.2, 0.2, 0.2))
    assert rule.metals == (("M3", (0.0, 0.2), ""), ("M4", (0.1, 0.1), ""))
    cuts = {ly.name: ly for ly in tech.layers if ly.type == "CUT"}
    assert cuts["V1"].spacing == pytest.approx(0.2) and cuts["V3"].spacing == pytest.approx(0.4)


def test_import_layers_grid_rules(fixture_design):
    """Every LEF routing layer, each with its own WIDTH, SPACING, SPACINGTABLE and DIRECTION
    (this replaces the old single-width test: one max width, three layers, square vias)."""
    d = fixture_design
    assert [ly.name for ly in d.layers] == ["M1", "M2", "M3", "M4"]  # the wide M4 too
    assert d.die == (0.0, 0.0, 20.0, 12.0)
    assert d.grid.pitch == pytest.approx(0.4) and d.grid.origin == pytest.approx((0.2, 0.2))  # on the tracks
    assert d.imported.fine  # M4: 0.8 + 0.8 > 0.4
    assert [(ly.width, ly.spacing, ly.direction) for ly in d.layers] == [
        (0.16, 0.16, "horizontal"), (0.16, 0.16, "vertical"), (0.16, 0.16, "horizontal"), (0.8, 0.8, "vertical")]
    assert [ly.directions for ly in d.layers] == ["all"] * 4  # octilinear by default
    assert d.layers[0].spacing_table is None
    assert d.layers[1].spacing_table == SpacingTable(lengths=(0.0, 1.0), widths=(0.0, 0.5),
                                                     spacings=((0.16, 0.2), (0.2, 0.3)))
    t4 = d.layers[3].spacing_table
    assert t4.spacing(0.8) == pytest.approx(0.9) and t4.spacing(1.6, 1.5) == pytest.approx(1.0)
    # Rules stay as the defaults (the widest layer): every layer has its own values
    assert d.rules.wire_width == pytest.approx(0.8) and d.rules.spacing == pytest.approx(0.8)
    tech = Tech.of(d)
    assert [tech.width(i) for i in range(4)] == [0.16, 0.16, 0.16, 0.8]


def test_import_vias_real_rectangles(fixture_design):
    d = fixture_design
    assert d.imported.via_names == ("V12", "V23", "V34GEN")
    v12, v23, v34 = d.vias
    # V12: DEFAULT, metal at least the wire width (V12_THIN is smaller but too narrow; V12_BIG
    # is not DEFAULT); off-centre rectangles, M2 the bounding box of its two rectangles
    assert (v12.lower, v12.upper) == ("M1", "M2")
    assert v12.bottom == (-0.1, -0.08, 0.14, 0.08)
    assert v12.cut == (-0.08, -0.08, 0.08, 0.08)
    assert v12.top == (-0.08, -0.1, 0.08, 0.14)
    assert v12.cut_spacing == pytest.approx(0.2)  # V1 SPACING
    assert v12.size == pytest.approx(0.28)  # the largest extent, both ways
    assert (v23.bottom, v23.top) == ((-0.08, -0.1, 0.08, 0.1), (-0.1, -0.08, 0.1, 0.08))
    # V34GEN (VIARULE GENERATE): the cut grown by the enclosure, the larger overhang along the
    # layer's preferred direction (M3 horizontal), and at least the wire width (M4: 0.8)
    assert v34.cut == (-0.2, -0.2, 0.2, 0.2)
    assert v34.bottom == pytest.approx((-0.4, -0.2, 0.4, 0.2))
    assert v34.top == pytest.approx((-0.4, -0.4, 0.4, 0.4))
    assert v34.cut_spacing == pytest.approx(0.4)
    assert [name for name, _ in d.imported.generated_vias] == ["V34GEN"]
    assert any("no fixed VIA between M3 and M4" in w for w in d.warnings)
    tech = Tech.of(d)
    assert tech.via(0).bottom == v12.bottom and tech.via(0).top == v12.top


def test_wiring_modes():
    octo = load_def(DEF, LEFS)
    man = load_def(DEF, LEFS, wiring="manhattan")
    assert [ly.directions for ly in octo.layers] == ["all"] * 4
    assert [ly.directions for ly in man.layers] == ["horizontal", "vertical", "horizontal", "vertical"]
    assert man.imported.wiring == "manhattan" and octo.imported.wiring == "octilinear"
    with pytest.raises(DesignError, match="--wiring"):
        load_def(DEF, LEFS, wiring="diagonal")


def test_wiring_manhattan_without_direction(tmp_path):
    """A layer with no LEF DIRECTION gets horizontal and vertical moves in Manhattan mode."""
    lef = tmp_path / "tech.lef"
    lef.write_text(LEFS[0].read_text().replace("  DIRECTION HORIZONTAL ;\n  PITCH 0.4 ;\n  WIDTH 0.16 ;\n  SPACING 0.16 ;\n"
                                               "  SPACING 0.2 ENDOFLINE",
                                               "  PITCH 0.4 ;\n  WIDTH 0.16 ;\n  SPACING 0.16 ;\n"
                                               "  SPACING 0.2 ENDOFLINE"))
    d = load_def(DEF, [lef, LEFS[1]], wiring="manhattan")
    assert [ly.directions for ly in d.layers] == ["horizontal", "vertical", "manhattan", "vertical"]
    assert d.layers[2].direction is None


def test_import_nets_and_transformed_pins(fixture_design):
    d = fixture_design
    assert [n.name for n in d.nets] == ["in", "n1", "n2", "out"]  # 'lone' has one terminal
    assert [len(n.pins) for n in d.nets] == [2, 3, 2, 2]
    pins = _pins(d, "in")
    assert pins["PIN in"].shapes == (("M2", (0.9, 0.0, 1.1, 0.4)),)  # IO pin, PLACED + shape
    # the IO pin on the top metal M4 is imported as such
    assert _pins(d, "out")["PIN out"].shapes == (("M4", (18.8, 6.0, 19.6, 6.8)),)
    assert pins["u1/A"].shapes == (("M1", (2.2, 1.6, 2.6, 2.4)),)  # N at (2, 0)
    # u2 is FS at (8, 4): y -> 4 + (4 - y)
    assert _pins(d, "n1")["u2/A"].shapes == (("M1", (8.2, 5.6, 8.6, 6.4)),)
    # an L-shaped pin keeps both rectangles; the main rect is the larger one
    y = _pins(d, "n1")["u1/Y"]
    assert set(y.shapes) == {("M1", (3.0, 1.0, 3.4, 3.0)), ("M1", (2.7, 2.7, 3.4, 3.0))}
    assert y.rect == (3.0, 1.0, 3.4, 3.0)
    # two PORTs of one pin are one terminal
    assert len(_pins(d, "n1")["u3/A"].shapes) == 2
    # u4 is FN at (14, 8): x -> 14 + (2.4 - x); its Y pin is on M1 and M2
    yo = _pins(d, "out")["u4/Y"]
    assert set(yo.shapes) == {("M1", (14.2, 9.8, 14.8, 10.2)), ("M2", (14.3, 9.0, 14.6, 11.0))}
    assert yo.layer == "M1"


def test_import_obstacles_and_warnings(fixture_design):
    d = fixture_design
    by = {}
    for o in d.obstacles:
        by.setdefault(o.path, []).append((o.layer, tuple(round(v, 6) for v in o.polygon.bounds)))
    assert ("M1", (2.2, 0.5, 2.6, 1.2)) in by["u1/OBS"]  # cell OBS, placed
    assert ("M1", (12.95, 1.0, 13.25, 1.3)) in by["u3/OBS"]  # V1 OBS blocks the metal below
    assert by["VDD wiring"] == [("M1", (0.0, 3.8, 20.0, 4.2)), ("M2", (10.0, 4.0, 10.4, 11.6))]
    assert ("M1", (2.0, 3.8, 3.6, 4.2)) in by["u1/VDD (pin)"]  # unconnected power pin
    assert {lay for lay, _ in by["u3/Y (pin)"]} == {"M1", "M2"}  # pin of the 1-terminal net
    assert by["PIN/VDD (pin)"] == [("M3", (10.0, 11.2, 10.4, 11.6))]
    text = "\n".join(d.warnings)
    assert "REGIONS" in text
    assert "1 net(s) with fewer than 2 terminals" in text
    assert "not routed" not in text.replace("1 net(s) with fewer than 2 terminals not routed", "")


def test_import_layer_choice_and_errors(tmp_path):
    d = load_def(DEF, LEFS, layers=["M1", "M2"])
    assert [ly.name for ly in d.layers] == ["M1", "M2"]
    # the IO pin of 'out' is on M4, not routed: mapped onto the nearest routed layer, M2
    assert _pins(d, "out")["PIN out"].shapes == (("M2", (18.8, 6.0, 19.6, 6.8)),)
    assert any("only on M4, which is not routed, are mapped onto M2" in w and "out/PIN out" in w
               for w in d.warnings)
    assert [v.name for v in d.vias] == ["V1_V12"]
    d3 = load_def(DEF, LEFS, layers=3)  # a count from the lowest pin layer up
    assert [ly.name for ly in d3.layers] == ["M1", "M2", "M3"]
    assert _pins(d3, "out")["PIN out"].layer == "M3"
    assert not d3.imported.fine  # 0.16 + 0.16 <= 0.4 on every routed layer
    assert d3.rules.wire_width == pytest.approx(0.16)
    with pytest.raises(DesignError, match="LEF file not found"):
        load_def(DEF, [tmp_path / "missing.lef"])
    with pytest.raises(DesignError, match="no TYPE ROUTING layer"):
        load_def(DEF, [DATA / "cells.lef"])
    with pytest.raises(DesignError, match="adjacent"):
        load_def(DEF, LEFS, layers=["M1", "M3"])
    bad = tmp_path / "bad.def"
    bad.write_text("VERSION 5.8 ;\nDESIGN x ;\nDIEAREA ( 0 0 ) ( 1 1 ) ;\nEND DESIGN\n")
    with pytest.raises(DesignError, match="DIEAREA|UNITS"):
        load_def(bad, LEFS)


def test_parse_def_connectivity():
    info = parse_def(DEF.read_text())
    assert info.units == 1000 and info.design == "fixture"
    nets = {n.name: n for n in info.nets}
    assert nets["n1"].terms == [("u1", "Y"), ("u2", "A"), ("u3", "A")]
    assert nets["in"].terms[0] == ("PIN", "in")
    assert info.io_pins["VDD"] == ("VDD", "POWER")
    assert info.special == ["VDD"]


def test_fixture_routes_clean(fixture_routed, fixture_design):
    result, written = fixture_routed
    assert not result.failed
    report = er.check_gds(fixture_design, written["gds"])
    assert report.ok, report.summary()
    # some pin was joined at a shape other than its main rect, or on another layer
    assert result.total_vias > 0


def _read_def(path: Path, lefs, dbu: float) -> db.Layout:
    opt = db.LoadLayoutOptions()
    cfg = opt.lefdef_config
    cfg.read_lef_with_def = False
    cfg.lef_files = [str(Path(p).resolve()) for p in lefs]
    cfg.macro_resolution_mode = 1
    cfg.net_property_name = 1
    cfg.dbu = dbu
    cfg.produce_labels = True
    cfg.produce_lef_labels = True
    opt.lefdef_config = cfg
    layout = db.Layout()
    layout.read(str(path), opt)
    return layout


def _check_routed_def(result, def_path: Path, lefs, units: int) -> None:
    """KLayout reads the routed DEF with the input LEFs: every routed wire segment lies in the
    copper KLayout made for its net on its layer, and every via is there."""
    layout = _read_def(def_path, lefs, 1.0 / units)
    top = layout.top_cell()
    per_net: dict[tuple[str, str], db.Region] = {}
    for li in layout.layer_indexes():
        name = layout.get_info(li).name
        for s in top.shapes(li).each():
            if s.is_text() or s.property(1) is None:
                continue
            per_net.setdefault((name, str(s.property(1))), db.Region()).insert(s.polygon)
    vias = 0
    for inst in top.each_inst():
        if inst.cell.name.startswith("VIA_"):
            vias += 1
    checked = 0
    for nr in result.nets:
        if nr.status != "routed":
            continue
        for wire in nr.wires:
            region = per_net.get((wire.layer, nr.name))
            assert region is not None, f"net {nr.name}: nothing on {wire.layer} in the routed DEF"
            for a, b in zip(wire.points, wire.points[1:]):
                pa = db.Point(round(a[0] * units), round(a[1] * units))
                pb = db.Point(round(b[0] * units), round(b[1] * units))
                seg = db.Region(db.Path([pa, pb], 2).polygon())
                assert (seg - region).is_empty(), f"net {nr.name}: segment {a}-{b} on {wire.layer} missing"
                checked += 1
    assert checked > 0
    special_vias = result.design.imported.text.count("viagen")  # Watchdog's power vias (0 in the fixture)
    assert vias >= result.total_vias
    assert vias - result.total_vias <= special_vias


def test_routed_def_keeps_input_and_reads_back(fixture_routed):
    result, written = fixture_routed
    text = written["def"].read_text()
    src = result.design.imported.text
    assert "+ ROUTED" in text
    # the generated M3-M4 via, if the routing uses it, is defined in a VIAS section of its own
    assert ("VIAS 1 ;\n- V34GEN " in text) == (" V34GEN\n" in text)
    text = re.sub(r"^VIAS 1 ;\n- V34GEN [^\n]*\nEND VIAS\n\n", "", text, flags=re.M)
    # before NETS nothing changes; removing what the writer added to NETS gives the input back
    cut = src.index("\nNETS ")
    assert text[:cut] == src[:cut]
    assert re.sub(r"\n  \+ ROUTED [^;]*?\n  (?=;)", "", text[cut:]) == src[cut:]
    assert "lef" not in written  # the input LEFs are the technology
    _check_routed_def(result, written["def"], LEFS, 1000)


def test_routed_def_is_deterministic(fixture_design):
    a = routed_def_text(er.route(fixture_design))
    b = routed_def_text(er.route(load_def(DEF, LEFS)))
    assert a == b


@pytest.mark.skipif(not (REAL / "watchdog").is_dir(), reason="../shared/designs-real is absent")
def test_watchdog_end_to_end(tmp_path):
    wd = REAL / "watchdog"
    lefs = [wd / "osu018_stdcells.lef"]
    design = load_def(wd / "Watchdog_unroute.def", lefs)
    assert len(design.nets) == 33
    assert sum(len(n.pins) for n in design.nets) == 96
    result = er.route(design)
    written = er.write_all(result, tmp_path, ["gds", "def"])
    report = er.check_gds(design, written["gds"], failed_nets=[n.name for n in result.failed])
    assert report.ok, report.summary()
    assert not result.failed, [(n.name, n.reason) for n in result.failed]
    _check_routed_def(result, written["def"], lefs, 100)


def _synthetic(design, net_wiring):
    """A RoutingResult with the given {net: (wires, vias)} routed (no router involved)."""
    nets = []
    for n in design.nets:
        wires, vias = net_wiring.get(n.name, ([], []))
        nets.append(NetResult(name=n.name, status="routed" if n.name in net_wiring else "failed",
                              pins=len(n.pins), wires=list(wires), vias=list(vias)))
    return RoutingResult(design=design, nets=nets, algorithm="era", order="hpwl")


def test_routed_def_defines_generated_vias(fixture_design, tmp_path):
    """A via from a VIARULE GENERATE is defined in the routed DEF's VIAS section (a new one
    here: the fixture has none) by its rectangles, and KLayout draws it on M3, V3 and M4;
    LEF vias are written by their LEF name."""
    d = fixture_design
    result = _synthetic(d, {"out": ([Wire("M3", ((17.0, 6.2), (19.0, 6.2)))],
                                    [Via(2, 19.0, 6.2), Via(0, 17.0, 6.2)])})
    text = routed_def_text(result)
    assert "VIAS 1 ;\n- V34GEN + RECT M3 ( -400 -200 ) ( 400 200 ) + RECT V3 ( -200 -200 ) ( 200 200 ) " \
           "+ RECT M4 ( -400 -400 ) ( 400 400 ) ;\nEND VIAS\n\nCOMPONENTS" in text
    assert "NEW M3 ( 19000 6200 ) V34GEN" in text and "NEW M1 ( 17000 6200 ) V12" in text
    path = tmp_path / "out.def"
    path.write_text(text)
    layout = _read_def(path, LEFS, 0.001)
    cells = {inst.cell.name: inst for inst in layout.top_cell().each_inst() if inst.cell.name.startswith("VIA_")}
    assert set(cells) == {"VIA_V34GEN", "VIA_V12"}
    got = {}
    for li in layout.layer_indexes():
        r = db.Region(cells["VIA_V34GEN"].cell.begin_shapes_rec(li))
        if not r.is_empty():
            got[layout.get_info(li).name] = r.bbox()
    assert got == {"M3": db.Box(-400, -200, 400, 200), "V3": db.Box(-200, -200, 200, 200),
                   "M4": db.Box(-400, -400, 400, 400)}
    # V12's real (off-centre) metal, from the LEF
    m1 = next(li for li in layout.layer_indexes() if layout.get_info(li).name == "M1")
    assert db.Region(cells["VIA_V12"].cell.begin_shapes_rec(m1)).bbox() == db.Box(-100, -80, 140, 80)


def test_routed_def_adds_to_an_existing_vias_section(fixture_design):
    import dataclasses

    d = fixture_design
    src = d.imported.text.replace("COMPONENTS 4 ;", "VIAS 1 ;\n- own + RECT M1 ( 0 0 ) ( 10 10 ) ;\nEND VIAS\n\n"
                                  "COMPONENTS 4 ;")
    d2 = dataclasses.replace(d, imported=dataclasses.replace(d.imported, text=src))
    text = routed_def_text(_synthetic(d2, {"out": ([], [Via(2, 19.0, 6.2)])}))
    assert "VIAS 2 ;\n- own + RECT M1 ( 0 0 ) ( 10 10 ) ;\n- V34GEN + RECT M3" in text
    # without a generated via in use, the VIAS section is left alone
    text = routed_def_text(_synthetic(d2, {"out": ([], [Via(0, 19.0, 6.2)])}))
    assert "VIAS 1 ;" in text and "V34GEN" not in text


def _escaped_def(tmp_path) -> Path:
    text = DEF.read_text()
    text = text.replace("- n1 ( u1 Y )", r"- dpath.a_lt_b$in0\[10\] ( u1 Y )")
    text = text.replace("- n2 ( u2 Y )", r"- ctrl.state.out\[1\] ( u2 Y )")
    path = tmp_path / "escaped.def"
    path.write_text(text)
    return path


def test_escaped_net_names_round_trip(tmp_path):
    """The design holds net names as the DEF spells them (escapes included); the routed DEF
    writes them unchanged, and KLayout reads them back as `unescape` says."""
    path = _escaped_def(tmp_path)
    d = load_def(path, LEFS)
    names = [n.name for n in d.nets]
    assert r"dpath.a_lt_b$in0\[10\]" in names and r"ctrl.state.out\[1\]" in names
    assert unescape(r"dpath.a_lt_b$in0\[10\]") == "dpath.a_lt_b$in0[10]"
    net = r"dpath.a_lt_b$in0\[10\]"
    assert len(next(n for n in d.nets if n.name == net).pins) == 3  # its terminals were found
    text = routed_def_text(_synthetic(d, {net: ([Wire("M1", ((3.0, 2.2), (5.0, 2.2)))], [])}))
    entry = text[text.index(r"- dpath.a_lt_b$in0\[10\] ( u1 Y ) ( u2 A ) ( u3 A ) + USE SIGNAL"):]
    assert entry.split(";", 1)[0].split("+ ROUTED ")[1].strip() == "M1 ( 3000 2200 0 ) ( 5000 * 0 )"
    out = tmp_path / "routed.def"
    out.write_text(text)
    layout = _read_def(out, LEFS, 0.001)
    props = {str(s.property(1)) for li in layout.layer_indexes() for s in layout.top_cell().shapes(li).each()
             if s.property(1) is not None}
    assert "dpath.a_lt_b$in0[10]" in props
    # routed for real, the DEF check matches the names KLayout reads to the design's
    result = er.route(d)
    assert not result.failed
    written = er.write_all(result, tmp_path / "routed", ["gds", "def"])
    assert r"- dpath.a_lt_b$in0\[10\] ( u1 Y )" in written["def"].read_text()
    rep = er.check_def(d, written["def"], LEFS)
    assert rep.ok, rep.summary()


@pytest.mark.skipif(not (REAL / "gcd_sky130").is_dir(), reason="../shared/designs-real is absent")
def test_gcd_imports_every_net_and_layer(tmp_path):
    g = REAL / "gcd_sky130"
    d = load_def(g / "gcd_sky130.def", [g / "sky130hs.tlef", g / "sky130_fd_sc_hs_merged.lef"])
    assert [ly.name for ly in d.layers] == ["li1", "met1", "met2", "met3", "met4", "met5"]
    assert len(d.nets) == 411  # the 20 nets with IO pins on met3 too
    assert [(ly.width, ly.spacing) for ly in d.layers] == [(0.17, 0.17), (0.14, 0.14), (0.14, 0.14),
                                                           (0.3, 0.3), (0.3, 0.3), (1.6, 1.6)]
    assert d.imported.via_names == ("L1M1_PR", "M1M2_PR", "M2M3_PR", "M3M4_PR", "M4M5_PR")
    assert d.vias[0].top == (-0.145, -0.115, 0.145, 0.115)  # met1 (horizontal) metal along x
    assert d.grid.pitch == pytest.approx(0.24) and d.imported.fine
    io = [p for n in d.nets for p in n.pins if p.path.split("/", 1)[1].startswith("PIN ")]
    assert {p.layer for p in io} >= {"met2", "met3"}
    assert any(n.name == r"dpath.a_lt_b$in0\[10\]" for n in d.nets)  # the DEF spelling
    # the routed DEF writes the DEF spelling and the LEF via names; KLayout reads the net
    # unescaped and draws the real L1M1_PR via (li1 0.17 square, met1 0.29 x 0.23)
    net = next(n for n in d.nets if n.name == r"dpath.a_lt_b$in0\[10\]")
    x, y = d.grid.origin[0] + 100 * d.grid.pitch, d.grid.origin[1] + 100 * d.grid.pitch
    result = _synthetic(d, {net.name: ([Wire("met1", ((x, y), (x + 2 * d.grid.pitch, y)))], [Via(0, x, y)])})
    text = routed_def_text(result)
    assert f"NEW li1 ( {round(x * 1000)} {round(y * 1000)} ) L1M1_PR" in text
    out = tmp_path / "gcd.def"
    out.write_text(text)
    layout = _read_def(out, [g / "sky130hs.tlef", g / "sky130_fd_sc_hs_merged.lef"], 0.001)
    top = layout.top_cell()
    names = {layout.get_info(li).name: li for li in layout.layer_indexes()}
    props = {str(sh.property(1)) for sh in top.shapes(names["met1"]).each() if sh.property(1) is not None}
    assert unescape(net.name) in props
    via = next(inst for inst in top.each_inst() if inst.cell.name == "VIA_L1M1_PR")
    assert db.Region(via.cell.begin_shapes_rec(names["li1"])).bbox() == db.Box(-85, -85, 85, 85)
    assert db.Region(via.cell.begin_shapes_rec(names["met1"])).bbox() == db.Box(-145, -115, 145, 115)


@pytest.mark.skipif(not (REAL / "ispd18_test1").is_dir(), reason="../shared/designs-real is absent")
def test_ispd18_imports_all_nine_layers():
    g = REAL / "ispd18_test1"
    d = load_def(g / "ispd18_test1.input.def", [g / "ispd18_test1.input.lef"], wiring="manhattan")
    assert [ly.name for ly in d.layers] == [f"Metal{k}" for k in range(1, 10)]
    assert [ly.directions for ly in d.layers] == ["horizontal", "vertical"] * 4 + ["horizontal"]
    assert len(d.nets) == 3152
    assert d.layers[0].width == 0.06 and d.layers[1].width == 0.07
    assert d.layers[0].spacing_table.spacing(0.1) == pytest.approx(0.1)
    assert d.imported.via_names[0] == "VIA12_1C" and d.imported.via_names[5] == "VIA6_0_HV"
    assert d.vias[5].bottom == (-0.26, -0.2, 0.26, 0.2)
    nodes = len(d.layers) * ((d.die[2] - d.die[0]) / d.grid.pitch) * ((d.die[3] - d.die[1]) / d.grid.pitch)
    assert d.grid.pitch == pytest.approx(0.095) and nodes <= 40_000_000


def test_node_cap_coarsens_the_grid():
    d = load_def(DEF, LEFS, max_nodes=5_000)
    assert d.grid.pitch == pytest.approx(0.8)  # 0.4: 4 layers x 51 x 31 = 6324 nodes; 0.8: 1664
    assert any("grid pitch coarsened from 0.4 to 0.8 um" in w for w in d.warnings)


def test_fixture_routes_manhattan_clean_on_gds_and_def(tmp_path):
    """Manhattan wiring: every wire on its layer's preferred direction; the generated M3-M4
    via is used (the IO pin is on M4) and both checks pass, the DEF check reading the via
    from the routed DEF's VIAS section."""
    d = load_def(DEF, LEFS, wiring="manhattan")
    result = er.route(d)
    assert not result.failed, [(n.name, n.reason) for n in result.failed]
    horizontal = {ly.name: ly.direction == "horizontal" for ly in d.layers}
    for nr in result.nets:
        for wire in nr.wires:
            for (x0, y0), (x1, y1) in zip(wire.points, wire.points[1:]):
                if horizontal[wire.layer]:
                    assert abs(y1 - y0) < 1e-9, (nr.name, wire)
                else:
                    assert abs(x1 - x0) < 1e-9, (nr.name, wire)
    assert any(v.index == 2 for nr in result.nets for v in nr.vias)
    written = er.write_all(result, tmp_path, ["gds", "def"])
    assert "- V34GEN + RECT M3" in written["def"].read_text()
    gds = er.check_gds(d, written["gds"])
    assert gds.ok, gds.summary()
    rep = er.check_def(d, written["def"], LEFS)
    assert rep.ok, rep.summary()


def _invoke(*args):
    from typer.testing import CliRunner

    from era_route.cli import app

    return CliRunner().invoke(app, [str(a) for a in args])


def test_cli_routes_a_def(tmp_path):
    r = _invoke(DEF, "--lef", LEFS[0], "--lef", LEFS[1], "-o", tmp_path, "-q", "--check",
                "--formats", "gds,def,json")
    assert r.exit_code == 0, r.output
    assert "era-route: warning: DEF: REGIONS" in r.output  # warnings go out one line each
    assert "check: OK" in r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "fixture.def", "fixture.def.lyrdb", "fixture.gds", "fixture.gds.lyrdb", "fixture.lyp", "fixture.report.json",
        "fixture.timings.json"]


def test_cli_def_input_errors(tmp_path):
    r = _invoke(DEF, "-o", tmp_path / "a", "-q")
    assert r.exit_code == 2 and "needs its LEF files" in r.output
    r = _invoke(DEF, "--lef", tmp_path / "nope.lef", "-o", tmp_path / "b", "-q")
    assert r.exit_code == 2 and "LEF file not found" in r.output
    r = _invoke(DEF, "--lef", LEFS[0], "--lef", LEFS[1], "--layers", "M1,M7", "-o", tmp_path / "c", "-q")
    assert r.exit_code == 2 and "--layers" in r.output
    r = _invoke(DEF, "--lef", LEFS[0], "--lef", LEFS[1], "--wiring", "diagonal", "-o", tmp_path / "d", "-q")
    assert r.exit_code == 2 and "--wiring" in r.output and "octilinear, manhattan" in r.output
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_walled_in_pin_nodes_are_dropped_on_retry():
    """Router._escaping keeps the entry nodes a wire can leave; a net whose nearest pin node
    is walled in still routes through the pin's other node."""
    import numpy as np

    from era_route.model import Pin
    from era_route.router import Router

    ring = [[1.9, 1.9, 2.1, 6.1], [5.9, 1.9, 6.1, 6.1], [1.9, 1.9, 6.1, 2.1], [1.9, 5.9, 6.1, 6.1]]
    d = er.load_design({
        "name": "walled", "die": [0, 0, 20, 10], "grid": {"pitch": 1.0, "origin": [0, 0]},
        "rules": {"wire_width": 0.2, "spacing": 0.2},
        "obstacles": [{"rect": r} for r in ring],
        "nets": [{"name": "a", "pins": [{"at": [4, 8]}, {"at": [4, 4]}]}]})
    # pin 1: two shapes, one inside the ring (the nearer to pin 0: the first goal), one outside
    import dataclasses
    inner, outer = (3.8, 3.8, 4.2, 4.2), (9.8, 3.8, 10.2, 4.2)
    pin = Pin(layer="M1", rect=inner, path="nets[0].pins[1]", shapes=(("M1", inner), ("M1", outer)))
    net = dataclasses.replace(d.nets[0], pins=(d.nets[0].pins[0], pin))
    d = dataclasses.replace(d, nets=(net,))
    r = Router(d)
    nodes = np.array([[0, 4, 4], [0, 4, 10]])
    r._release(0, True)  # as while net 0 routes: its own pin halo is free
    assert r._escaping(nodes, r.searcher).tolist() == [[0, 4, 10]]
    assert r._escaping(nodes[:1], r.searcher).tolist() == [[0, 4, 4]]  # one node: kept as is
    # without the retry the search to the walled-in node fails
    _, _, reason = r._grow_tree(d.nets[0], r.sites[0], None, [r._free(s.nodes) for s in r.sites[0]])
    assert reason is not None and "no path" in reason
    r._release(0, False)
    res = r.route_net(0)
    assert res.status == "routed", res.reason
    assert res.wires[-1].points[-1] == (10.0, 4.0) or res.wires[0].points[0] == (10.0, 4.0)
