"""LEF/DEF import (era_route.lefdef) and the routed DEF (outputs.def_routed).

The fixture in tests/data/lefdef/ is the project's own (three metals plus a wide fourth,
two cells with OBS, a two-PORT pin and a pin on two layers, IO pins, a power net, a
single-terminal net, a REGIONS section); it runs in every test run. The Watchdog design
of ../shared/designs-real runs when that directory is present.
"""

from __future__ import annotations

import re
from pathlib import Path

import klayout.db as db
import pytest

import era_route as er
from era_route.errors import DesignError
from era_route.lefdef import ImportedDesign, load_def, parse_def, parse_lef_tech
from era_route.outputs.def_routed import routed_def_text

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
    assert routing["M3"].spacing == pytest.approx(0.16)  # the ENDOFLINE rule is not the minimum
    assert routing["M4"].width == pytest.approx(0.8)
    assert [v.name for v in tech.vias] == ["V12", "V23", "V34"]  # macros are not vias


def test_import_layers_grid_rules(fixture_design):
    d = fixture_design
    assert [ly.name for ly in d.layers] == ["M1", "M2", "M3"]  # M4 is 5x wider: not routed
    assert d.die == (0.0, 0.0, 20.0, 12.0)
    assert d.grid.pitch == pytest.approx(0.4) and d.grid.origin == pytest.approx((0.2, 0.2))  # on the tracks
    assert d.rules.wire_width == pytest.approx(0.16) and d.rules.spacing == pytest.approx(0.16)
    # the via square covers the LEF via's metal on both layers (+-0.1)
    assert [(v.lower, v.upper, v.size) for v in d.vias] == [("M1", "M2", pytest.approx(0.2)),
                                                            ("M2", "M3", pytest.approx(0.2))]
    assert d.imported.via_names == ("V12", "V23")


def test_import_nets_and_transformed_pins(fixture_design):
    d = fixture_design
    assert [n.name for n in d.nets] == ["in", "n1", "n2", "out"]  # 'lone' has one terminal
    assert [len(n.pins) for n in d.nets] == [2, 3, 2, 2]
    pins = _pins(d, "in")
    assert pins["PIN in"].shapes == (("M2", (0.9, 0.0, 1.1, 0.4)),)  # IO pin, PLACED + shape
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
    assert "layers M4 not routed" in text


def test_import_layer_choice_and_errors(tmp_path):
    d = load_def(DEF, LEFS, layers=["M1", "M2"])
    assert [ly.name for ly in d.layers] == ["M1", "M2"]
    assert "out" not in [n.name for n in d.nets]  # its IO pin is on M3
    assert any("net out not routed" in w for w in d.warnings)
    d4 = load_def(DEF, LEFS, layers=4)
    assert d4.rules.wire_width == pytest.approx(0.8)  # the widest routed layer sets the width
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
        "fixture.def", "fixture.gds", "fixture.report.json", "fixture.timings.json"]


def test_cli_def_input_errors(tmp_path):
    r = _invoke(DEF, "-o", tmp_path / "a", "-q")
    assert r.exit_code == 2 and "needs its LEF files" in r.output
    r = _invoke(DEF, "--lef", tmp_path / "nope.lef", "-o", tmp_path / "b", "-q")
    assert r.exit_code == 2 and "LEF file not found" in r.output
    r = _invoke(DEF, "--lef", LEFS[0], "--lef", LEFS[1], "--layers", "M1,M7", "-o", tmp_path / "c", "-q")
    assert r.exit_code == 2 and "--layers" in r.output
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
