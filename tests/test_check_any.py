"""The checker on layouts era-route did not write (issue 13): qrouter's routed Watchdog, a GDS
drawn by another tool, DEF names ending in a backslash; the KLayout report database (.lyrdb),
layer properties (.lyp) and PNG; a design without a via between two of its layers."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import klayout.db as db
import pytest
from typer.testing import CliRunner

import era_route as er
from era_route.check import KINDS, _def_rename, _def_vias, check_def, check_gds
from era_route.cli import app
from era_route.errors import CheckError, DesignError
from era_route.lefdef import load_def
from era_route.model import Design, GridSpec, Layer, Net, Pin, Rules, ViaDef

HERE = Path(__file__).parent
QR_DEF = HERE / "data" / "qrouter" / "Watchdog_qr.def"
REAL = Path(__file__).resolve().parents[2] / "shared" / "designs-real"
WD = REAL / "watchdog"
needs_watchdog = pytest.mark.skipif(not (WD / "Watchdog_unroute.def").is_file(),
                                    reason="../shared/designs-real/watchdog is absent")


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


def off_die_rows(report):
    return sorted((o.net, o.layer, tuple(round(v, 3) for v in o.bbox)) for o in report.off_die)


# --------------------------------------------------------------------------- qrouter's Watchdog

#: the verdict on qrouter's routed Watchdog, established by reading its DEF and LEF: `timeout`'s
#: IO pin (metal3, 0.3 x 0.3 at (44.8, 5.0)) straddles the die's right edge x = 44.8, and
#: qrouter's outermost metal2 track lies on that edge. Its M3_M2 via at the pin ends in the
#: pin and is fine; but the wire then runs 1 um down the edge on metal2 to a M2_M1 via at
#: (44.8, 4.0) and a metal1 wire ending there, away from the pin: their copper sticks out of
#: the die by 0.15-0.2 um, where a neighbouring block may draw its own. Real violations.
WATCHDOG_OFF_DIE = [
    ("timeout", "metal1", (40.65, 3.85, 44.95, 4.15)),  # metal1 wire, its end half a width out
    ("timeout", "metal1", (44.6, 3.8, 45.0, 4.2)),  # M2_M1 via metal at (44.8, 4.0)
    ("timeout", "metal2", (44.6, 3.8, 45.0, 4.2)),  # the same via
    ("timeout", "metal2", (44.65, 3.85, 44.95, 5.15)),  # metal2 wire along the edge
]


@pytest.fixture(scope="module")
def watchdog():
    if not (WD / "Watchdog_unroute.def").is_file():
        pytest.skip("../shared/designs-real/watchdog is absent")
    return load_def(WD / "Watchdog_unroute.def", [WD / "osu018_stdcells.lef"])


def _qr_variant(tmp_path: Path, text: str, name: str = "qr.def") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


@needs_watchdog
def test_qrouter_watchdog_verdict(watchdog):
    rep = check_def(watchdog, QR_DEF, [WD / "osu018_stdcells.lef"])
    assert off_die_rows(rep) == WATCHDOG_OFF_DIE, rep.summary()
    others = {k: getattr(rep, k) for k in KINDS if k != "off_die" and getattr(rep, k)}
    assert others == {}, rep.summary()  # no open, no unnamed via, no short, no spacing
    # the two SPECIALNETS pin stubs of signal nets are copper: 421 NETS pieces + 2
    assert rep.stats["pieces"] == 423


@needs_watchdog
def test_qrouter_lone_vias_belong_to_their_net():
    units, vias, special = _def_vias(QR_DEF.read_text())
    assert units == 100 and sum(len(v) for v in vias.values()) == 179
    # `NEW metal2 ( 1600 800 ) M3_M2`, `NEW metal3 ( 1600 800 ) M4_M3`: vias alone at one point
    assert vias[("M3_M2", 1600, 800)] == ["counter.clear"]
    assert vias[("M4_M3", 1600, 800)] == ["counter.clear"]
    assert vias[("M2_M1", 2160, 680)] == ["counter.tff0.out"]
    assert special == {"counter.tff2.out", "_0_", "vdd", "gnd"}


@needs_watchdog
def test_lone_via_on_another_nets_wire_is_a_short(watchdog, tmp_path):
    """The DEF text decides a via's net: a via of `_9_` dropped alone onto `_1_`'s metal1 wire
    shorts them (guessing the net from the touching copper would have called it `_1_`'s)."""
    text = QR_DEF.read_text().replace("+ ROUTED metal1 ( 3120 700 ) ( 2880 * ) ;",
                                      "+ ROUTED metal1 ( 3120 700 ) ( 2880 * )\n  NEW metal1 ( 3680 600 ) M2_M1 ;")
    rep = check_def(watchdog, _qr_variant(tmp_path, text), [WD / "osu018_stdcells.lef"])
    # its metal2 lands on counter.tff0.out's metal2 wire there too
    assert {(s.net_a, s.net_b, s.layer) for s in rep.shorts} == {("_1_", "_9_", "metal1"),
                                                                ("_9_", "counter.tff0.out", "metal2")}, rep.summary()


@needs_watchdog
def test_special_wiring_of_a_signal_net_is_its_copper(watchdog, tmp_path):
    """qrouter's SPECIALNETS stub of `_0_`, moved onto `_7_`'s metal1 wire, shorts them."""
    text = QR_DEF.read_text().replace("+ ROUTED metal1 40 ( 2465 1200 ) ( 2510 * ) ;",
                                      "+ ROUTED metal1 40 ( 1500 1300 ) ( 1620 * ) ;")
    rep = check_def(watchdog, _qr_variant(tmp_path, text), [WD / "osu018_stdcells.lef"])
    assert ("_0_", "_7_", "metal1") in {(s.net_a, s.net_b, s.layer) for s in rep.shorts}, rep.summary()


@needs_watchdog
def test_wire_ending_in_a_pin_across_the_die_edge(watchdog, tmp_path):
    """Only `timeout`'s M3_M2 via, centred in its own pin across the edge, is excused: moved
    within the pin it still is; moved out of it (still on the edge), it is off the die."""
    text = QR_DEF.read_text().replace("+ ROUTED metal2 ( 4480 500 ) M3_M2",
                                      "+ ROUTED metal2 ( 4480 510 ) M3_M2")
    rep = check_def(watchdog, _qr_variant(tmp_path, text), [WD / "osu018_stdcells.lef"])
    assert off_die_rows(rep) == WATCHDOG_OFF_DIE  # centre (44.8, 5.1) is inside the pin: excused
    text = QR_DEF.read_text().replace("+ ROUTED metal2 ( 4480 500 ) M3_M2",
                                      "+ ROUTED metal2 ( 4480 420 ) M3_M2")
    rep = check_def(watchdog, _qr_variant(tmp_path, text, "b.def"), [WD / "osu018_stdcells.lef"])
    assert ("timeout", "metal3", (44.6, 4.0, 45.0, 4.4)) in off_die_rows(rep), rep.summary()


@needs_watchdog
def test_backslash_names_in_both_defs(watchdog, tmp_path):
    """qflow's `\\name\\` spelling in the design and the routed DEF: the same verdict."""
    bs = "\\counter.clear_bF$buf0\\"
    src = (WD / "Watchdog_unroute.def").read_text().replace("counter.clear", bs)
    design = load_def(_qr_variant(tmp_path, src, "unrouted.def"), [WD / "osu018_stdcells.lef"])
    assert bs in {n.name for n in design.nets}
    routed = _qr_variant(tmp_path, QR_DEF.read_text().replace("counter.clear", bs))
    rep = check_def(design, routed, [WD / "osu018_stdcells.lef"])
    assert off_die_rows(rep) == WATCHDOG_OFF_DIE and len(rep.violations()) == 4, rep.summary()


@needs_watchdog
def test_cli_checks_qrouter_layout_and_writes_rdb(tmp_path):
    routed = tmp_path / "Watchdog_qr.def"
    shutil.copy(QR_DEF, routed)
    r = invoke("check", WD / "Watchdog_unroute.def", routed, "--lef", WD / "osu018_stdcells.lef")
    assert r.exit_code == 3, r.output
    assert "4 off-die" in r.output and "timeout (4)" in r.output
    rdb = load_rdb(tmp_path / "Watchdog_qr.def.lyrdb")
    assert rdb.top_cell_name == "Watchdog"
    items = list(rdb.each_item())
    assert len(items) == 4 and all(rdb.category_by_id(i.category_id()).name() == "off-die" for i in items)
    assert all(i.comment == "timeout" for i in items)


# --------------------------------------------------------------------------- DEF names with a backslash

BS_NAMES = ("\\foo.bar_bF$buf0\\", "\\foo.bar_bF$buf1\\")


def bs_design():
    return er.load_design({
        "name": "bs", "die": [0, 0, 20, 12], "grid": {"pitch": 1.0},
        "rules": {"wire_width": 0.4, "spacing": 0.4},
        "layers": [{"name": "M1", "gds": [10, 0]}, {"name": "M2", "gds": [20, 0]}],
        "nets": [{"name": BS_NAMES[0], "pins": [{"at": [2.5, 2.5]}, {"at": [16.5, 8.5], "layer": "M2"}]},
                 {"name": BS_NAMES[1], "pins": [{"at": [2.5, 8.5]}, {"at": [16.5, 2.5]}]},
                 {"name": "plain", "pins": [{"at": [9.5, 0.5]}, {"at": [9.5, 11.5], "layer": "M2"}]}]})


def test_def_with_names_ending_in_backslash(tmp_path):
    design = bs_design()
    result = er.route(design)
    assert not result.failed
    files = er.write_all(result, tmp_path, ["def"])
    text = files["def"].read_text()
    # qflow writes the name and the next token on one line: KLayout's reader then fails
    joined = re.sub(r"\\\n\s+\+ ROUTED", r"\\ + ROUTED", text)
    assert joined.count("\\ + ROUTED") == 2
    one_line = tmp_path / "one_line.def"
    one_line.write_text(joined)
    with pytest.raises(RuntimeError, match="Expected token"):
        db.Layout().read(str(one_line), db.LoadLayoutOptions())
    for path in (files["def"], one_line):
        rep = check_def(design, path, [files["lef"]])
        assert rep.ok and rep.stats["pieces"] > 0, rep.summary()
    new, back = _def_rename(joined)
    assert sorted(back.values()) == sorted(BS_NAMES) and not any(n in new for n in BS_NAMES)


def test_backslash_name_short_is_named_as_the_design_spells_it(tmp_path):
    design = bs_design()
    result = er.route(design)
    files = er.write_all(result, tmp_path, ["def"])
    text = files["def"].read_text()
    # buf1's first wire drawn onto buf0's first pin
    text = text.replace("+ ROUTED M1 ( 2500 8500 0 ) ( 7500 3500 0 )",
                        "+ ROUTED M1 ( 2500 2500 0 ) ( 2500 8500 0 ) ( 7500 3500 0 )")
    bad = tmp_path / "bad.def"
    bad.write_text(text)
    rep = check_def(design, bad, [files["lef"]])
    assert [(s.net_a, s.net_b) for s in rep.shorts] == [BS_NAMES], rep.summary()
    assert rep.malformed == []


# --------------------------------------------------------------------------- a GDS from another tool

W1, W2 = 0.3, 0.4  # M1, M2 widths; spacing 0.3 / 0.4


def two_layer_design(name: str = "demo") -> Design:
    layers = (Layer("M1", (1, 0), width=W1, spacing=0.3), Layer("M2", (2, 0), width=W2, spacing=0.4))
    via = ViaDef("V1", (3, 0), 0.5, "M1", "M2", cut=(-0.1, -0.1, 0.1, 0.1), cut_spacing=0.3)
    nets = (Net("a", (Pin(rect=(1.0, 1.0, 2.0, 2.0), layer="M1", path="a.p0"),
                      Pin(rect=(15.0, 9.0, 16.0, 10.0), layer="M2", path="a.p1")), path="a"),
            Net("b", (Pin(rect=(1.0, 8.0, 2.0, 9.0), layer="M1", path="b.p0"),
                      Pin(rect=(15.0, 2.0, 16.0, 3.0), layer="M2", path="b.p1")), path="b"))
    return Design(name, "um", (0.0, 0.0, 20.0, 12.0), GridSpec(1.0, (0.5, 0.5)), Rules(W1, 0.3, 1.0),
                  layers, (via,), (), nets)


def other_tool_gds(path: Path, extra_top: bool = False, short: bool = False) -> Path:
    """Two nets on two layers as another tool draws them: top cell TOP (not the design's name),
    dbu 0.5 nm, flat-ended and square-ended paths, a round path, boxes, a polygon, vias as
    instances of a via cell; every shape of a net with GDS property 1 = its name."""
    ly = db.Layout()
    ly.dbu = 0.0005
    top = ly.create_cell("TOP")
    m1, m2, cut = ly.layer(1, 0), ly.layer(2, 0), ly.layer(3, 0)
    via = ly.create_cell("via_m1m2")
    for li, h in ((m1, 0.25), (m2, 0.25), (cut, 0.1)):
        via.shapes(li).insert(db.DBox(-h, -h, h, h))

    def put(li, shape, net):
        top.shapes(li).insert(shape).set_property(1, net)

    def place(x, y, net):  # the via cell's shapes have no net: the instance has it
        top.insert(db.DCellInstArray(via.cell_index(), db.DTrans(db.DVector(x, y))),
                   ly.properties_id([[1, net]]))

    # net a: a flat-ended M1 path from its pin, a via, a square-ended M2 path with a bend
    put(m1, db.DPath([db.DPoint(1.5, 1.5), db.DPoint(6.0, 1.5)], W1, 0.0, 0.0), "a")
    place(6.0, 1.5, "a")
    put(m2, db.DPath([db.DPoint(6.0, 1.5), db.DPoint(6.0, 9.5), db.DPoint(15.5, 9.5)], W2, W2 / 2, W2 / 2), "a")
    # net b: an M1 polygon (an L) from its pin, a box, a via, a round-ended wider M2 path
    put(m1, db.DPolygon([db.DPoint(1.5, 8.35), db.DPoint(9.15, 8.35), db.DPoint(9.15, 3.0),
                         db.DPoint(8.85, 3.0), db.DPoint(8.85, 8.05), db.DPoint(1.5, 8.05)]), "b")
    put(m1, db.DBox(8.7, 2.4, 9.3, 3.2), "b")
    place(9.0, 2.7, "b")
    put(m2, db.DPath([db.DPoint(9.0, 2.7), db.DPoint(15.5, 2.5)], 0.5, 0.25, 0.25, True), "b")
    if short:  # b's M1 stub crossing a's M1 wire at (5, 1.5)
        put(m1, db.DBox(4.85, 1.2, 5.15, 2.0), "b")
    if extra_top:
        ly.create_cell("OTHER").shapes(m1).insert(db.DBox(0, 0, 1, 1))
    ly.write(str(path))
    return path


def test_gds_from_another_tool_is_clean(tmp_path):
    d = two_layer_design()
    rep = check_gds(d, other_tool_gds(tmp_path / "other.gds"))
    assert rep.ok, rep.summary()
    assert rep.cell == "TOP" and rep.stats["cuts"] == 2 and rep.stats["pieces"] >= 8


def test_gds_from_another_tool_seeded_short(tmp_path):
    d = two_layer_design()
    rep = check_gds(d, other_tool_gds(tmp_path / "other.gds", short=True))
    assert [(s.net_a, s.net_b, s.layer) for s in rep.shorts] == [("a", "b", "M1")], rep.summary()


def test_a_wire_ending_on_a_pin_edge_joins_the_pin_for_minimum_area(tmp_path):
    """A flat wire end exactly on a pin's edge (as ispd18_test1's stubs end): read back from
    the layout, 150200 dbu is 150.20000000000002 um, the design's pin edge 150.2; the piece
    is the pin and the wire together, above AREA, not the wire and via pad alone (0.0109)."""
    layers = (Layer("M1", (1, 0), width=0.06, spacing=0.06, min_area=0.02),
              Layer("M2", (2, 0), width=0.07, spacing=0.07))
    via = ViaDef("V1", (3, 0), 0.07, "M1", "M2", bottom=(-0.065, -0.035, 0.065, 0.035),
                 cut=(-0.035, -0.035, 0.035, 0.035), top=(-0.035, -0.065, 0.035, 0.065))
    net = Net("a", (Pin(rect=(149.86, 83.085, 150.2, 83.165), layer="M1", path="a.p0"),
                    Pin(rect=(150.2, 85.0, 150.4, 85.2), layer="M2", path="a.p1")), path="a")
    d = Design("edge", "um", (140.0, 80.0, 160.0, 90.0), GridSpec(0.095, (140.0, 80.0)), Rules(0.06, 0.06, 1.0),
               layers, (via,), (), (net,))

    def layout(name: str, x0: float):
        """The M1 wire from x0 to the via at 150.295, the via, and M2 up to the other pin."""
        ly = db.Layout()
        ly.dbu = 0.001
        top = ly.create_cell("edge")
        m1, m2, cut = ly.layer(1, 0), ly.layer(2, 0), ly.layer(3, 0)
        for li, shape in ((m1, db.DPath([db.DPoint(x0, 83.125), db.DPoint(150.295, 83.125)], 0.06, 0.0, 0.0)),
                          (m1, db.DBox(150.23, 83.09, 150.36, 83.16)), (cut, db.DBox(150.26, 83.09, 150.33, 83.16)),
                          (m2, db.DBox(150.26, 83.06, 150.33, 83.19)),
                          (m2, db.DPath([db.DPoint(150.295, 83.125), db.DPoint(150.295, 85.1)], 0.07, 0.0, 0.0))):
            top.shapes(li).insert(shape).set_property(1, "a")
        ly.write(str(tmp_path / name))
        return tmp_path / name

    assert 150200 * 0.001 != 150.2  # the float the layout reads back is not the design's
    rep = check_gds(d, layout("edge.gds", 150.2))
    assert rep.ok, rep.summary()
    # the same wire a little short of the pin is a piece of its own, below the area
    rep = check_gds(d, layout("gap.gds", 150.21))
    assert [(v.net, v.layer) for v in rep.min_area] == [("a", "M1")], rep.summary()


def test_several_top_cells_need_cell(tmp_path):
    d = two_layer_design()
    path = other_tool_gds(tmp_path / "two.gds", extra_top=True)
    with pytest.raises(CheckError, match="2 top cells \\(OTHER, TOP\\): choose one with --cell"):
        check_gds(d, path)
    assert check_gds(d, path, cell="TOP").ok


def test_cli_cell_option(tmp_path):
    design = tmp_path / "demo.json"
    design.write_text('{"name": "demo", "die": [0, 0, 20, 12], "grid": {"pitch": 1.0}, '
                      '"rules": {"wire_width": 0.3, "spacing": 0.3}, '
                      '"layers": [{"name": "M1", "gds": [1, 0]}, {"name": "M2", "gds": [2, 0], "width": 0.4, '
                      '"spacing": 0.4}], "vias": [{"name": "V1", "gds": [3, 0], "size": 0.5, '
                      '"cut": [-0.1, -0.1, 0.1, 0.1], "bottom": [-0.25, -0.25, 0.25, 0.25], '
                      '"top": [-0.25, -0.25, 0.25, 0.25], "cut_spacing": 0.3}], '
                      '"nets": [{"name": "a", "pins": [{"rect": [1, 1, 2, 2]}, {"rect": [15, 9, 16, 10], '
                      '"layer": "M2"}]}, {"name": "b", "pins": [{"rect": [1, 8, 2, 9]}, '
                      '{"rect": [15, 2, 16, 3], "layer": "M2"}]}]}')
    gds = other_tool_gds(tmp_path / "two.gds", extra_top=True)
    r = invoke("check", design, gds)
    assert r.exit_code == 2 and len(r.output.strip().splitlines()) == 1, r.output
    assert "--cell" in r.output and not (tmp_path / "two.gds.lyrdb").exists()
    r = invoke("check", design, gds, "--cell", "TOP")
    assert r.exit_code == 0 and "check: OK" in r.output, r.output
    assert (tmp_path / "two.gds.lyrdb").is_file()
    r = invoke("check", design, gds, "--cell", "NOPE", "--no-rdb")
    assert r.exit_code == 2 and "no cell named 'NOPE'" in r.output


# --------------------------------------------------------------------------- .lyrdb, .lyp, .png


def load_rdb(path: Path):
    import klayout.rdb as rdb

    database = rdb.ReportDatabase("")
    database.load(str(path))
    return database


def test_rdb_of_a_seeded_violation(tmp_path):
    d = two_layer_design()
    gds = other_tool_gds(tmp_path / "other.gds", short=True)
    rep = check_gds(d, gds)
    from era_route.rdb import write_rdb

    path = write_rdb(rep, tmp_path / "other.gds.lyrdb", source="other.gds")
    database = load_rdb(path)
    assert [c.name() for c in database.each_category()] == [k.replace("_", "-") for k in KINDS]
    assert database.num_items() == len(rep.violations()) >= 1
    assert database.top_cell_name == "TOP"
    shorts = [i for i in database.each_item() if database.category_by_id(i.category_id()).name() == "shorts"]
    assert len(shorts) == 1 and shorts[0].comment == "a, b"
    boxes = [v.box() for v in shorts[0].each_value() if v.is_box()]
    texts = [v.string() for v in shorts[0].each_value() if v.is_string()]
    assert len(boxes) == 1 and boxes[0].contains(db.DPoint(*rep.shorts[0].location))
    assert 4.8 <= rep.shorts[0].location[0] <= 5.2 and 1.2 <= rep.shorts[0].location[1] <= 1.8
    assert texts and "short a / b on M1" in texts[0]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left
    assert write_rdb(rep, tmp_path / "again.lyrdb", source="other.gds").read_bytes() == path.read_bytes()


def test_rdb_write_interrupted_leaves_nothing(tmp_path, monkeypatch):
    import klayout.rdb as rdb

    from era_route.rdb import write_rdb

    def boom(self, path):
        Path(path).write_text("half")
        raise KeyboardInterrupt

    monkeypatch.setattr(rdb.ReportDatabase, "save", boom)
    with pytest.raises(KeyboardInterrupt):
        write_rdb(er.CheckReport(), tmp_path / "x.lyrdb")
    assert list(tmp_path.iterdir()) == []


def test_opens_carry_their_pin_groups(tmp_path):
    d = two_layer_design()
    ly = db.Layout()
    ly.create_cell("TOP")
    path = tmp_path / "empty.gds"
    ly.write(str(path))
    rep = check_gds(d, path)
    assert sorted(o.net for o in rep.opens) == ["a", "b"]
    a = next(o for o in rep.opens if o.net == "a")
    assert sorted(a.boxes) == [(1.0, 1.0, 2.0, 2.0), (15.0, 9.0, 16.0, 10.0)]


TECH3 = HERE.parent / "designs" / "tech3.json"


def test_route_check_writes_rdb_lyp_and_png(tmp_path):
    import klayout.lay as lay

    out = tmp_path / "out"
    r = invoke(TECH3, "-o", out, "-q", "--check", "--formats", "gds,def,png")
    assert r.exit_code == 0, r.output
    name = er.load_design(TECH3).name
    for kind in ("gds", "def"):
        database = load_rdb(out / f"{name}.{kind}.lyrdb")
        assert database.num_items() == 0 and len(list(database.each_category())) == len(KINDS)
    lyp = out / f"{name}.lyp"
    view = lay.LayoutView()
    view.load_layer_props(str(lyp))
    entries = {}
    it = view.begin_layers()
    while not it.at_end():
        node = it.current()
        entries[node.name] = (node.source_layer, node.source_datatype, node.fill_color, node.dither_pattern)
        it.next()
    design = er.load_design(TECH3)
    for layer in design.layers:
        L, D = layer.gds
        wires, pins, obst = (entries[f"{layer.name} {k}"] for k in ("wires", "pins", "obstacles"))
        assert (wires[:2], pins[:2], obst[:2]) == ((L, D), (L, D + 1), (L, D + 2))
        assert len({wires[2:], pins[2:], obst[2:]}) == 3  # told apart by colour and stipple
    for via in design.vias:
        cut = next(v for k, v in entries.items() if k.startswith(f"{via.name} cuts"))
        assert cut[:2] == tuple(via.gds)
    assert entries["die"][:2] == (0, 0)
    png = (out / f"{name}.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    again = tmp_path / "again"
    assert invoke(TECH3, "-o", again, "-q", "--formats", "gds,png").exit_code == 0
    assert (again / f"{name}.lyp").read_bytes() == lyp.read_bytes()
    assert (again / f"{name}.png").read_bytes() == png
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


def test_check_rdb_option_errors(tmp_path):
    d = tmp_path / "x.json"
    shutil.copy(TECH3, d)
    r = invoke("check", d, tmp_path / "missing.gds", "--rdb", tmp_path / "r.lyrdb")
    assert r.exit_code == 2
    gds = tmp_path / "a.gds"
    ly = db.Layout()
    ly.create_cell(er.load_design(TECH3).name)
    ly.write(str(gds))
    r = invoke("check", d, gds, "--rdb", tmp_path / "r.txt")
    assert r.exit_code == 2 and "--rdb" in r.output and not (tmp_path / "r.txt").exists()
    r = invoke("check", d, gds, "--rdb", tmp_path / "no" / "r.lyrdb")
    assert r.exit_code == 2 and "--rdb" in r.output
    r = invoke("check", d, gds, "--rdb", tmp_path / "r.lyrdb")
    assert r.exit_code == 3 and (tmp_path / "r.lyrdb").is_file()  # opens: nothing routed
    assert load_rdb(tmp_path / "r.lyrdb").num_items() == len(er.load_design(TECH3).nets)


# --------------------------------------------------------------------------- a pair without a via


def test_route_refuses_a_pair_without_via():
    d = two_layer_design()
    layers = d.layers + (Layer("M3", (4, 0), width=0.4, spacing=0.4),)
    bad = Design(d.name, d.units, d.die, d.grid, d.rules, layers, d.vias, (), d.nets)
    with pytest.raises(DesignError, match="^vias: no via joins layers M2 and M3$"):
        er.route(bad)
    single = Design(d.name, d.units, d.die, d.grid, d.rules, d.layers[:1], (), (), ())
    er.route(single)  # one layer needs no via


def test_def_design_without_via_between_two_layers(tmp_path):
    data = HERE / "data" / "lefdef"
    tech = (data / "tech.lef").read_text()
    cut = re.sub(r"(?s)VIARULE \S+ GENERATE.*?END \S+\n", "", tech)
    assert cut != tech
    (tmp_path / "tech.lef").write_text(cut)
    out = tmp_path / "out"
    r = invoke(data / "fixture.def", "--lef", tmp_path / "tech.lef", "--lef", data / "cells.lef", "-o", out, "-q")
    assert r.exit_code == 2, r.output
    assert r.output.strip().splitlines()[-1].startswith("era-route: error: ")
    assert "vias: no via joins layers M3 and M4" in r.output and not out.exists()
