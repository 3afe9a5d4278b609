"""The KLayout engine (era_route.drc) against the native checker: seeded violations, each
found by both; the example designs and fuzzed designs routed and checked by both, which must
agree violation by violation; qrouter's routed Watchdog when qrouter is installed."""

from __future__ import annotations

import shutil
from dataclasses import replace
import subprocess
from pathlib import Path

import klayout.db as db
import pytest

import era_route as er
from agree import differences, keys
from era_route.check import KINDS, check_gds
from era_route.drc import klayout_check, klayout_check_gds
from era_route.model import (Design, EndOfLine, GridSpec, Layer, Net, Obstacle, Pin, Rules, SpacingTable,
                             ViaDef)

ROOT = Path(__file__).resolve().parent.parent
W, S = 0.2, 0.2
EOL = EndOfLine(spacing=0.4, width=0.25, within=0.05)


def design(nets, obstacles=()) -> Design:
    """Two layers; M1 with AREA 0.5 um^2 and SPACING 0.4 ENDOFLINE 0.25 WITHIN 0.05."""
    return Design(
        name="top", units="um", die=(0.0, 0.0, 20.0, 20.0), grid=GridSpec(pitch=0.5, origin=(0.0, 0.0)),
        rules=Rules(wire_width=W, spacing=S, via_cost=1.0),
        layers=(Layer("M1", (10, 0), min_area=0.5, end_of_line=EOL), Layer("M2", (20, 0))),
        vias=(ViaDef("V12", (15, 0), 0.3, "M1", "M2", cut_spacing=0.3),),
        obstacles=tuple(obstacles),
        nets=tuple(Net(n, tuple(Pin(layer=l, rect=r) for l, r in pins), path=f"nets[{i}]")
                   for i, (n, pins) in enumerate(nets.items())),
    )


def layout(path, d: Design, boxes=(), paths=(), cuts=()) -> Path:
    """boxes: (net, layer, rect); paths: (net, layer, points) round-ended; cuts: (net, rect)."""
    ly = db.Layout()
    ly.dbu = 0.001
    top = ly.create_cell(d.name)
    gds = {layer.name: layer.gds for layer in d.layers}
    for net, lname, r in boxes:
        top.shapes(ly.layer(*gds[lname])).insert(db.DBox(*r)).set_property(1, net)
    for net, lname, pts in paths:
        p = db.DPath([db.DPoint(x, y) for x, y in pts], W, W / 2, W / 2, True)
        top.shapes(ly.layer(*gds[lname])).insert(p).set_property(1, net)
    for net, r in cuts:
        top.shapes(ly.layer(15, 0)).insert(db.DBox(*r)).set_property(1, net)
    ly.write(str(path))
    return Path(path)


def wire(net, y, x0=2.0, x1=10.0, layer="M1"):
    return (net, layer, (x0, y - W / 2, x1, y + W / 2))


def pins(y, x0=2.0, x1=10.0, layer="M1"):
    return [(layer, (x0, y - W / 2, x0 + W, y + W / 2)), (layer, (x1 - W, y - W / 2, x1, y + W / 2))]


def both(d, path):
    return check_gds(d, path), klayout_check_gds(d, path)


def test_clean_agrees(tmp_path):
    d = design({"A": pins(5), "B": pins(8)})
    a, b = both(d, layout(tmp_path / "a.gds", d, boxes=[wire("A", 5), wire("B", 8)]))
    assert a.ok and b.ok, (a.summary(), b.summary())


SEEDED = {
    # name: (nets, boxes, paths, cuts, the kind both must report)
    "short": ({"A": pins(5), "B": pins(5.15)}, [wire("A", 5), wire("B", 5.15)], [], [], "shorts"),
    "spacing": ({"A": pins(5), "B": pins(5.3)}, [wire("A", 5), wire("B", 5.3)], [], [], "spacing"),
    "open": ({"A": pins(5), "B": pins(8)}, [wire("A", 5, x1=6.0), wire("B", 8)], [], [], "opens"),
    "width": ({"A": pins(5), "B": pins(8)}, [("A", "M1", (2, 4.95, 10, 5.05)), wire("B", 8)], [], [], "width"),
    "off_die": ({"A": pins(5), "B": pins(8)}, [wire("A", 5), wire("B", 8, x1=20.5)], [], [], "off_die"),
    "enclosure": ({"A": pins(5), "B": pins(8)}, [wire("A", 5), wire("B", 8), ("A", "M1", (5.85, 4.85, 6.15, 5.15))],
                  [], [("A", (5.9, 4.9, 6.1, 5.1))], "enclosure"),
    "min_area": ({"A": pins(5, layer="M2"), "B": pins(8)},
                 [wire("A", 5, layer="M2"), wire("B", 8), ("A", "M1", (5.85, 4.85, 6.15, 5.15))],
                 [], [("A", (5.9, 4.9, 6.1, 5.1))], "min_area"),
    "end_of_line": ({"A": pins(5), "B": [("M1", (10.3, 3.0, 10.5, 3.2)), ("M1", (10.3, 6.8, 10.5, 7.0))]},
                    [wire("A", 5), ("B", "M1", (10.3, 3.0, 10.5, 7.0))], [], [], "end_of_line"),
    "cut_spacing": ({"A": pins(5, layer="M2"), "B": pins(5.4, layer="M2")},
                    [wire("A", 5, layer="M2"), wire("B", 5.4, layer="M2", x0=2.0, x1=12.0),
                     ("A", "M1", (5.0, 4.85, 7.0, 5.15)), ("B", "M1", (5.0, 5.25, 7.0, 5.55))],
                    [], [("A", (5.9, 4.9, 6.1, 5.1)), ("B", (5.9, 5.3, 6.1, 5.5))], "cut_spacing"),
    "spacing_round": ({"A": pins(5), "B": pins(5.35)}, [],
                      [("A", "M1", [(2.1, 5), (9.9, 5)]), ("B", "M1", [(2.1, 5.35), (9.9, 5.35)])], [], "spacing"),
}


@pytest.mark.parametrize("case", sorted(SEEDED))
def test_seeded_violation_found_by_both(tmp_path, case):
    nets, boxes, paths, cuts, kind = SEEDED[case]
    d = design(nets)
    a, b = both(d, layout(tmp_path / f"{case}.gds", d, boxes, paths, cuts))
    assert keys(a)[kind], a.summary()
    assert keys(b)[kind], b.summary()
    assert differences(a, b) == [], (a.summary(), b.summary())


def test_eol_is_not_plain_spacing(tmp_path):
    """The line end 0.3 um from B: legal by the spacing (0.2), not by the EOL rule (0.4);
    moved 0.45 um away it is legal; B beside the end, more than `within` off it, is legal."""
    for gap, bad in ((0.3, True), (0.45, False)):
        nets = {"A": pins(5), "B": [("M1", (10 + gap, 3.0, 10.2 + gap, 3.2)), ("M1", (10 + gap, 6.8, 10.2 + gap, 7.0))]}
        d = design(nets)
        a, b = both(d, layout(tmp_path / f"g{gap}.gds", d, [wire("A", 5), ("B", "M1", (10 + gap, 3.0, 10.2 + gap, 7.0))]))
        assert bool(a.end_of_line) == bad and bool(b.end_of_line) == bad, (gap, a.summary(), b.summary())
        assert not a.spacing and not b.spacing


def test_obstacle_spacing_agrees(tmp_path):
    from shapely.geometry import box
    d = design({"A": pins(5), "B": pins(8)}, obstacles=[Obstacle(box(4, 5.2, 6, 6), "M1", "obstacles[0]")])
    a, b = both(d, layout(tmp_path / "o.gds", d, boxes=[wire("A", 5), wire("B", 8)]))
    assert keys(a)["spacing"] == {(frozenset({"A", "<obstacle obstacles[0]>"}), "M1")}
    assert differences(a, b) == [], (a.summary(), b.summary())


def test_open_judged_on_own_copper_in_a_short(tmp_path):
    """A's wire is cut in two and B's copper bridges the gap: a short, and A open (its pins are
    joined only through B's copper); B, whose own copper joins its pins, is not open. Without
    the bridge (B routed apart) only A's open remains."""
    nets = {"A": pins(5), "B": pins(8)}
    d = design(nets)
    halves = [wire("A", 5, x1=5.0), wire("A", 5, x0=7.0)]
    bridge = [("B", "M1", (4.5, 4.9, 7.5, 5.1)), ("B", "M1", (5.9, 4.9, 6.1, 8.0)), wire("B", 8)]
    a, b = both(d, layout(tmp_path / "s.gds", d, boxes=halves + bridge))
    for r in (a, b):
        assert keys(r)["shorts"] == {frozenset({"A", "B"})}, r.summary()
        assert keys(r)["opens"] == {"A"}, r.summary()
    assert differences(a, b) == [], (a.summary(), b.summary())
    a, b = both(d, layout(tmp_path / "o.gds", d, boxes=halves + [wire("B", 8)]))
    assert keys(a)["opens"] == keys(b)["opens"] == {"A"}
    assert not a.shorts and not b.shorts


def test_open_in_a_short_through_vias(tmp_path):
    """A's two halves on M1 joined only by B's M2 bridge and B's vias: A open, and shorted to B;
    A's own via stack at one end (cut and M2 of A) does not join them either."""
    d = design({"A": pins(5), "B": pins(8)})
    via_a = [("A", "M1", (4.85, 4.85, 5.15, 5.15)), ("A", "M2", (4.85, 4.85, 5.15, 5.15))]
    via_b = [("B", "M1", (6.85, 4.85, 7.15, 5.15)), ("B", "M2", (6.85, 4.85, 7.15, 5.15))]
    bridge = [("B", "M2", (4.9, 4.9, 7.1, 5.1)), ("B", "M2", (6.9, 4.9, 7.1, 8.0)), wire("B", 8, layer="M2"),
              ("B", "M2", (9.8, 7.9, 10.0, 8.1)), ("B", "M1", (9.8, 7.9, 10.0, 8.1))]
    d = design({"A": pins(5), "B": pins(8, layer="M2")})
    boxes = [wire("A", 5, x1=5.1), wire("A", 5, x0=6.9)] + via_a + via_b + bridge
    cuts = [("A", (4.9, 4.9, 5.1, 5.1)), ("B", (6.9, 4.9, 7.1, 5.1))]
    a, b = both(d, layout(tmp_path / "v.gds", d, boxes=boxes, cuts=cuts))
    for r in (a, b):
        assert frozenset({"A", "B"}) in keys(r)["shorts"], r.summary()
        assert keys(r)["opens"] == {"A"}, r.summary()
    assert differences(a, b) == [], (a.summary(), b.summary())


#: M1's spacing table: 0.2 um, and 1.0 um where the wider shape is at least 2 um wide
TABLE = SpacingTable(lengths=(0.0,), widths=(0.0, 2.0), spacings=((0.2,), (1.0,)))
THIN_L = [(4.0, 6.0), (9.0, 6.0), (9.0, 6.4), (4.4, 6.4), (4.4, 11.0), (4.0, 11.0)]  # arms 0.4 wide, bbox 5 x 5
#: a thin arm along the wire and a 2.5 um square foot at its right end
FOOTED_L = [(2.0, 6.0), (6.0, 6.0), (6.0, 5.9), (8.5, 5.9), (8.5, 8.4), (6.0, 8.4), (6.0, 6.4), (2.0, 6.4)]


def table_design(nets, obstacles=()) -> Design:
    d = design(nets, obstacles)
    m1 = replace(d.layers[0], min_area=None, end_of_line=None, spacing_table=TABLE)
    return replace(d, layers=(m1, d.layers[1]))


def polygon_layout(path, d: Design, boxes=(), polygons=()) -> Path:
    """`layout` with (net, layer, points) polygons besides the boxes."""
    layout(path, d, boxes)
    ly = db.Layout()
    ly.read(str(path))
    gds = {layer.name: layer.gds for layer in d.layers}
    for net, lname, pts in polygons:
        shape = ly.top_cell().shapes(ly.layer(*gds[lname])).insert(db.DPolygon([db.DPoint(x, y) for x, y in pts]))
        shape.set_property(1, net)
    ly.write(str(path))
    return Path(path)


@pytest.mark.parametrize("case,expect", [
    # the thin L's bounding box is 5 um wide, but nowhere is the L 2 um wide: 0.9 um is legal
    ("thin", set()),
    # the foot is 2.5 um wide and 0.9 um from A's wire: the table's 1.0 um applies
    ("foot_near", {"A"}),
    # A's wire ends before the foot: it runs 0.9 um from the thin arm only (and > 1 um from the foot)
    ("foot_far", set()),
])
def test_spacing_table_width_of_a_polygon_obstacle(tmp_path, case, expect):
    """The width of a polygon, for the spacing table, is local: the widest rectangle inside it
    at the place measured (an opening), not its bounding box's shorter side."""
    from shapely.geometry import Polygon as SPolygon
    pts = THIN_L if case == "thin" else FOOTED_L
    x1 = 10.0 if case != "foot_far" else 4.8
    from shapely.geometry import box
    # a second obstacle, far off, after it: each violation must name the L
    obstacles = [Obstacle(SPolygon(pts), "M1", "obstacles[0]"), Obstacle(box(15, 15, 16, 16), "M1", "obstacles[1]")]
    d = table_design({"A": pins(5, x1=x1), "B": pins(2)}, obstacles=obstacles)
    a, b = both(d, layout(tmp_path / f"{case}.gds", d, boxes=[wire("A", 5, x1=x1), wire("B", 2)]))
    want = {(frozenset({n, "<obstacle obstacles[0]>"}), "M1") for n in expect}
    assert keys(a)["spacing"] == want, a.summary()
    assert keys(b)["spacing"] == want, b.summary()
    assert differences(a, b) == [], (a.summary(), b.summary())
    for v in a.spacing + b.spacing:
        assert v.required == 1.0 and abs(v.distance - 0.8) < 0.002  # 5.1 .. 5.9: the foot's bottom


@pytest.mark.parametrize("case,expect", [("thin", False), ("foot_near", True)])
def test_spacing_table_width_of_a_copper_polygon(tmp_path, case, expect):
    """The same for copper drawn as a polygon: net B's L (its pins on it) beside A's wire."""
    pts = THIN_L if case == "thin" else FOOTED_L
    x0, y0 = pts[0]
    b_pins = [("M1", (x0, y0, x0 + 0.2, y0 + 0.2)), ("M1", (pts[4][0] - 0.2, pts[4][1] - 0.2, *pts[4]))]
    d = table_design({"A": pins(5), "B": b_pins})
    a, b = both(d, polygon_layout(tmp_path / f"{case}.gds", d, boxes=[wire("A", 5)], polygons=[("B", "M1", pts)]))
    want = {(frozenset({"A", "B"}), "M1")} if expect else set()
    assert keys(a)["spacing"] == want, a.summary()
    assert keys(b)["spacing"] == want, b.summary()
    assert not a.opens and not b.opens
    assert differences(a, b) == [], (a.summary(), b.summary())


@pytest.mark.parametrize("case,expect", [
    # A's wire overlaps the side of A's 1.9 um pin: merged, they are 2.05 um wide, 0.8 um from
    # the obstacle, where the table's row for 2 um wants 1.0 um (each alone is narrow)
    ("obstacle", "<obstacle obstacles[0]>"),
    ("pin", "B"),  # the same with B's pin there instead of the obstacle
    ("inside", None),  # the wire within A's pin: merged, still 1.9 um wide
])
def test_spacing_table_width_of_merged_copper(tmp_path, case, expect):
    """The spacing table by the width of each net's merged copper, as DRC decks apply it: a
    wire beside its own pin is as wide as the two together."""
    from shapely.geometry import box
    x0 = 5.0 if case == "inside" else 5.85
    a_pins = [("M1", (4.0, 5.0, 5.9, 7.0)), ("M1", (x0, 10.0, x0 + W, 10.2))]
    other = (6.85, 5.0, 7.5, 7.0)
    nets = {"A": a_pins}
    boxes = [("A", "M1", (x0, 5.0, x0 + W, 10.2))]
    obstacles = []
    if case == "pin":
        nets["B"] = [("M1", other), ("M1", (9.0, 5.0, 9.2, 5.2))]
        boxes.append(("B", "M1", (7.5, 5.0, 9.2, 5.2)))
    else:
        obstacles = [Obstacle(box(*other), "M1", "obstacles[0]")]
    d = table_design(nets, obstacles=obstacles)
    a, b = both(d, layout(tmp_path / f"{case}.gds", d, boxes=boxes))
    want = set() if expect is None else {(frozenset({"A", expect}), "M1")}
    assert keys(a)["spacing"] == want, a.summary()
    assert keys(b)["spacing"] == want, b.summary()
    assert differences(a, b) == [], (a.summary(), b.summary())
    for v in a.spacing + b.spacing:
        assert v.required == 1.0 and abs(v.distance - 0.8) < 0.002


# --------------------------------------------------------------------------- routed designs


def _route_and_compare(d, tmp_path) -> list[str]:
    result = er.route(d)
    files = er.write_all(result, tmp_path, formats=("gds", "def"))
    failed = [n.name for n in result.failed]
    out = []
    native_gds = er.check_gds(d, files["gds"], failed_nets=failed)
    ours_gds = klayout_check(d, files["gds"], failed_nets=failed)
    out += [f"GDS {x}" for x in differences(native_gds, ours_gds)]
    native_def = er.check_def(d, files["def"], [files["lef"]], failed_nets=failed)
    ours_def = klayout_check(d, files["def"], [files["lef"]], failed_nets=failed)
    out += [f"DEF {x}" for x in differences(native_def, ours_def)]
    assert ours_gds.ok and ours_def.ok, (ours_gds.summary(), ours_def.summary())
    return out


@pytest.mark.parametrize("name", ["tiny", "board2", "tech3", "macro"])
def test_engines_agree_on_examples(tmp_path, name):
    d = er.load_design(ROOT / "designs" / f"{name}.json")
    assert _route_and_compare(d, tmp_path) == []


@pytest.mark.parametrize("seed", range(4))
def test_engines_agree_on_fuzzed(tmp_path, seed):
    from designgen import random_design
    d = er.load_design(random_design(seed=seed, size=(30, 40), max_nets=12, per_layer=True))
    assert _route_and_compare(d, tmp_path) == []


def test_engines_agree_on_a_round_end_beside_a_spacing_table(tmp_path):
    """Fuzzed seed 337 with drc_agree's spacing table on every layer (0.3 um more from 1.5 um
    wide): KLayout's negative sizing left a sliver outside a net's round-ended stub, which,
    grown back, made that narrow net "wide" (0.80 < 0.85 um, reported by the KLayout engine
    alone). The shrunk shapes are now clipped to the shapes."""
    from designgen import random_design
    raw = random_design(seed=337, size=(30, 50), max_nets=14, per_layer=True, max_polygons=2)
    for layer in raw["layers"]:
        s = layer.get("spacing", raw["rules"]["spacing"])
        layer["spacing_table"] = {"widths": [0, 1.5], "lengths": [0], "spacings": [[s], [s + 0.3]]}
    assert _route_and_compare(er.load_design(raw), tmp_path) == []


#: seeds whose mutated layouts once split the engines (a spacing the KLayout engine skipped in a
#: shorted net, a via landing on a pin alone, an obstacle named wrong, a round path end drawn
#: 0.5 % too big, a net's open hidden by the net it is shorted to: 193; a wire moved onto an
#: obstacle, which the KLayout engine marked by the overlap's centre alone and the native
#: engine at a corner of it 3.4 um away: 172), and two more
MUTATED_SEEDS = [6, 18, 48, 172, 183, 193, 200, 201]


@pytest.mark.parametrize("seed", MUTATED_SEEDS)
def test_engines_agree_on_mutated_fuzzed(tmp_path, seed):
    """A fuzzed design routed, then two of its shapes moved off the grid or deleted: shorts,
    spacing, opens, enclosure ... both engines must find the same."""
    from agree import mutate_gds
    from designgen import random_design
    d = er.load_design(random_design(seed=seed, size=(30, 50), max_nets=14, per_layer=True, max_polygons=2))
    result = er.route(d)
    failed = [n.name for n in result.failed]
    files = er.write_all(result, tmp_path, formats=("gds",))
    edits = mutate_gds(files["gds"], tmp_path / "m.gds", seed)
    native = check_gds(d, tmp_path / "m.gds", failed_nets=failed)
    ours = klayout_check_gds(d, tmp_path / "m.gds", failed_nets=failed)
    assert differences(native, ours) == [], (edits, native.summary(), ours.summary())


WATCHDOG = Path("/work/shared/designs-real/watchdog")
if not WATCHDOG.is_dir():
    WATCHDOG = ROOT.parent / "shared" / "designs-real" / "watchdog"


@pytest.mark.skipif(shutil.which("qrouter") is None or not WATCHDOG.is_dir(),
                    reason="needs qrouter and ../shared/designs-real/watchdog")
def test_engines_agree_on_qrouter_watchdog(tmp_path):
    for f in ("Watchdog_unroute.def", "osu018_stdcells.lef"):
        shutil.copy(WATCHDOG / f, tmp_path / f)
    (tmp_path / "route.cfg").write_text("lef osu018_stdcells.lef\nnum_layers 6\nvia_stack 1\n")
    (tmp_path / "run.tcl").write_text("read_config route.cfg\nread_def Watchdog_unroute.def\nstage1\n"
                                      "stage2 effort 100\nwrite_def Watchdog_qr.def\nquit\n")
    subprocess.run(["qrouter", "-nog", "-noc", "-s", "run.tcl"], cwd=tmp_path, capture_output=True, timeout=300)
    routed = tmp_path / "Watchdog_qr.def"
    if not routed.is_file():
        pytest.skip("qrouter did not write a routed DEF")
    lef = [tmp_path / "osu018_stdcells.lef"]
    d = er.load_def(tmp_path / "Watchdog_unroute.def", lef)
    native = er.check_def(d, routed, lef)
    ours = klayout_check(d, routed, lef)
    assert differences(native, ours) == [], (native.summary(), ours.summary())


def test_both_engines_find_our_routed_watchdog_clean(tmp_path):
    """era-route's own routed Watchdog, GDS and DEF, by both engines: clean. KLayout's DEF
    reader gives a wire segment shorter than its width as a box (0.2 x 0.3 um on metal2),
    which alone is narrower than the layer; on the net's merged copper it is not (it was
    12 false width violations from the KLayout engine)."""
    wd, d = _watchdog()
    result = er.route(d)
    files = er.write_all(result, tmp_path, formats=("gds", "def"))
    failed = [n.name for n in result.failed]
    lef = [wd / "osu018_stdcells.lef"]
    for path, lefs in ((files["gds"], []), (files["def"], lef)):
        native = check_gds(d, path, failed_nets=failed) if not lefs else er.check_def(d, path, lefs, failed_nets=failed)
        ours = klayout_check(d, path, lefs, failed_nets=failed)
        assert native.ok and ours.ok, (path.name, native.summary(), ours.summary())


# --------------------------------------------------------------------------- other tools' layouts


def _watchdog():
    from test_check_any import WD
    if not (WD / "Watchdog_unroute.def").is_file():
        pytest.skip("../shared/designs-real/watchdog is absent")
    return WD, er.load_def(WD / "Watchdog_unroute.def", [WD / "osu018_stdcells.lef"])


def test_engines_agree_on_committed_qrouter_watchdog():
    """tests/data/qrouter/Watchdog_qr.def: the same four off-die pieces of `timeout`, and
    nothing else, from both engines (the verdict test_check_any.py explains)."""
    from test_check_any import QR_DEF, WATCHDOG_OFF_DIE, off_die_rows
    wd, d = _watchdog()
    lef = [wd / "osu018_stdcells.lef"]
    native, ours = er.check_def(d, QR_DEF, lef), klayout_check(d, QR_DEF, lef)
    assert differences(native, ours) == [], (native.summary(), ours.summary())
    assert off_die_rows(ours) == WATCHDOG_OFF_DIE, ours.summary()
    assert [k for k in KINDS if k != "off_die" and getattr(ours, k)] == [], ours.summary()
    assert ours.stats["pieces"] == native.stats["pieces"] == 423


#: edits of qrouter's DEF (test_check_any.py's cases) -> what both engines must then report
WATCHDOG_VARIANTS = {
    # a via of _9_ alone on _1_'s metal1 wire (its metal2 on counter.tff0.out's): two shorts,
    # not a third between _1_ and counter.tff0.out, which touch only through _9_'s via
    "lone_via": (("+ ROUTED metal1 ( 3120 700 ) ( 2880 * ) ;",
                  "+ ROUTED metal1 ( 3120 700 ) ( 2880 * )\n  NEW metal1 ( 3680 600 ) M2_M1 ;"),
                 {frozenset({"_1_", "_9_"}), frozenset({"_9_", "counter.tff0.out"})}, 4),
    # _0_'s SPECIALNETS stub moved onto _7_'s metal1 wire
    "special_stub": (("+ ROUTED metal1 40 ( 2465 1200 ) ( 2510 * ) ;", "+ ROUTED metal1 40 ( 1500 1300 ) ( 1620 * ) ;"),
                     {frozenset({"_0_", "_7_"})}, 4),
    # timeout's via moved within its pin across the die edge (excused), and out of it (not)
    "edge_via_in_pin": (("+ ROUTED metal2 ( 4480 500 ) M3_M2", "+ ROUTED metal2 ( 4480 510 ) M3_M2"), set(), 4),
    "edge_via_off_pin": (("+ ROUTED metal2 ( 4480 500 ) M3_M2", "+ ROUTED metal2 ( 4480 420 ) M3_M2"), set(), 6),
}


@pytest.mark.parametrize("case", sorted(WATCHDOG_VARIANTS))
def test_engines_agree_on_edited_qrouter_watchdog(tmp_path, case):
    from test_check_any import QR_DEF
    wd, d = _watchdog()
    (old, new), shorts, n_off = WATCHDOG_VARIANTS[case]
    text = QR_DEF.read_text()
    assert old in text
    routed = tmp_path / "qr.def"
    routed.write_text(text.replace(old, new))
    lef = [wd / "osu018_stdcells.lef"]
    native, ours = er.check_def(d, routed, lef), klayout_check(d, routed, lef)
    assert differences(native, ours) == [], (native.summary(), ours.summary())
    assert keys(ours)["shorts"] == shorts, ours.summary()
    assert len(ours.off_die) == n_off, ours.summary()


def test_engines_agree_on_backslash_names_in_qrouter_watchdog(tmp_path):
    """qflow's `\\name\\` spelling in the design and the routed DEF (KLayout's reader cannot take
    it: each engine renames it in a copy of its own)."""
    from test_check_any import QR_DEF
    wd, _ = _watchdog()
    bs = "\\counter.clear_bF$buf0\\"
    src = tmp_path / "unrouted.def"
    src.write_text((wd / "Watchdog_unroute.def").read_text().replace("counter.clear", bs))
    lef = [wd / "osu018_stdcells.lef"]
    d = er.load_def(src, lef)
    routed = tmp_path / "qr.def"
    routed.write_text(QR_DEF.read_text().replace("counter.clear", bs))
    native, ours = er.check_def(d, routed, lef), klayout_check(d, routed, lef)
    assert differences(native, ours) == [], (native.summary(), ours.summary())
    assert len(ours.violations()) == 4 and not ours.opens, ours.summary()


def test_def_parsers_agree_on_qrouter_vias():
    """drc.py reads the vias' nets from the DEF text with a parser of its own: it finds what
    check.py's finds, lone vias (`NEW metal2 ( 1600 800 ) M3_M2`) included."""
    from test_check_any import QR_DEF

    from era_route.check import _def_vias
    from era_route.drc import _def_via_owners
    text = QR_DEF.read_text()
    units, owners, special = _def_via_owners(text)
    n_units, n_owners, n_special = _def_vias(text)
    assert (units, owners, set(special)) == (n_units, n_owners, n_special)
    assert owners[("M3_M2", 1600, 800)] == ["counter.clear"] and sum(map(len, owners.values())) == 179


@pytest.mark.parametrize("variant", ["clean", "short", "two_tops"])
def test_engines_agree_on_another_tools_gds(tmp_path, variant):
    """Flat- and square-ended paths, a round path, boxes, a polygon, via cells named on their
    instances, dbu 0.5 nm, top cell TOP (test_check_any.py's layout)."""
    from test_check_any import other_tool_gds, two_layer_design
    d = two_layer_design()
    gds = other_tool_gds(tmp_path / "other.gds", short=variant == "short", extra_top=variant == "two_tops")
    cell = "TOP" if variant == "two_tops" else None
    if cell:
        with pytest.raises(er.CheckError, match="2 top cells"):
            klayout_check_gds(d, gds)
    native, ours = check_gds(d, gds, cell=cell), klayout_check_gds(d, gds, cell=cell)
    assert differences(native, ours) == [], (native.summary(), ours.summary())
    assert ours.ok == (variant != "short") and ours.cell == "TOP", ours.summary()
    if variant == "short":
        assert keys(ours)["shorts"] == {frozenset({"a", "b"})} and len(ours.violations()) == 1


@pytest.mark.parametrize("variant", ["as_written", "one_line", "short"])
def test_engines_agree_on_backslash_names(tmp_path, variant):
    """era-route's DEF of nets named `\\foo.bar_bF$buf0\\`; joined onto one line as qflow writes
    it (KLayout's reader refuses that); and with a short between two such nets."""
    import re

    from test_check_any import BS_NAMES, bs_design
    d = bs_design()
    files = er.write_all(er.route(d), tmp_path, ["def"])
    text = files["def"].read_text()
    if variant == "one_line":
        text = re.sub(r"\\\n\s+\+ ROUTED", r"\\ + ROUTED", text)
    if variant == "short":
        text = text.replace("+ ROUTED M1 ( 2500 8500 0 ) ( 7500 3500 0 )",
                            "+ ROUTED M1 ( 2500 2500 0 ) ( 2500 8500 0 ) ( 7500 3500 0 )")
    routed = tmp_path / "routed.def"
    routed.write_text(text)
    native, ours = er.check_def(d, routed, [files["lef"]]), klayout_check(d, routed, [files["lef"]])
    assert differences(native, ours) == [], (native.summary(), ours.summary())
    assert ours.stats["pieces"] > 0 and not ours.malformed, ours.summary()
    assert [(s.net_a, s.net_b) for s in ours.shorts] == ([BS_NAMES] if variant == "short" else []), ours.summary()


# --------------------------------------------------------------------------- the rules in the model


def test_design_json_min_area_and_eol():
    base = {"name": "t", "die": [0, 0, 10, 10], "grid": {"pitch": 1.0}, "rules": {"wire_width": 0.4, "spacing": 0.4},
            "nets": [{"name": "a", "pins": [{"at": [1.5, 1.5]}, {"at": [5.5, 5.5]}]}]}
    d = er.load_design({**base, "layers": [{"name": "M1", "gds": [10, 0], "min_area": 0.5,
                                             "end_of_line": {"spacing": 0.4, "width": 0.25, "within": 0.05}}]})
    assert d.layers[0].min_area == 0.5 and d.layers[0].end_of_line == EndOfLine(0.4, 0.25, 0.05)
    nm = er.load_design({**base, "units": "nm", "die": [0, 0, 10000, 10000], "grid": {"pitch": 1000},
                         "rules": {"wire_width": 400, "spacing": 400},
                         "nets": [{"name": "a", "pins": [{"at": [1500, 1500]}, {"at": [5500, 5500]}]}],
                         "layers": [{"name": "M1", "gds": [10, 0], "min_area": 500000,
                                     "end_of_line": {"spacing": 400, "width": 250}}]})
    assert nm.layers[0].min_area == pytest.approx(0.5)
    assert nm.layers[0].end_of_line == EndOfLine(0.4, 0.25, 0.0)
    for bad, where in (({"min_area": -1}, "layers[0].min_area"), ({"end_of_line": {"spacing": 0.4}},
                                                                    "layers[0].end_of_line.width")):
        with pytest.raises(er.DesignError) as exc:
            er.load_design({**base, "layers": [{"name": "M1", "gds": [10, 0], **bad}]})
        assert str(exc.value).startswith(where)


REAL = Path("/work/shared/designs-real")
if not REAL.is_dir():
    REAL = ROOT.parent / "shared" / "designs-real"


@pytest.mark.skipif(not (REAL / "ispd18_test1").is_dir(), reason="needs ../shared/designs-real")
def test_lef_area_and_endofline_are_read():
    from era_route.lefdef import parse_lef_tech
    f = REAL / "ispd18_test1" / "ispd18_test1.input.lef"
    layers = {ly.name: ly for ly in parse_lef_tech([(str(f), f.read_text())]).layers}
    assert layers["Metal1"].min_area == 0.02 and layers["Metal1"].end_of_line == (0.09, 0.09, 0.025)
    assert layers["Metal2"].end_of_line == (0.1, 0.1, 0.035)
    assert layers["Metal1"].spacing == 0.06  # the EOL rule is not the layer's minimum spacing
    f = REAL / "gcd_sky130" / "sky130hs.tlef"
    layers = {ly.name: ly for ly in parse_lef_tech([(str(f), f.read_text())]).layers}
    assert layers["met3"].min_area == 0.24 and layers["met3"].end_of_line is None


def test_cli_engine(tmp_path):
    from typer.testing import CliRunner

    from era_route.cli import app
    nets, boxes, paths, cuts, _ = SEEDED["end_of_line"]
    d = design(nets)
    gds = layout(tmp_path / "e.gds", d, boxes, paths, cuts)
    # the design as JSON for the command line
    import json
    spec = {"name": "top", "die": [0, 0, 20, 20], "grid": {"pitch": 0.5, "origin": [0, 0]},
            "rules": {"wire_width": W, "spacing": S},
            "layers": [{"name": "M1", "gds": [10, 0], "min_area": 0.5,
                        "end_of_line": {"spacing": 0.4, "width": 0.25, "within": 0.05}},
                       {"name": "M2", "gds": [20, 0]}],
            "vias": [{"name": "V12", "gds": [15, 0], "size": 0.3, "cut_spacing": 0.3}],
            "nets": [{"name": n, "pins": [{"rect": list(r), "layer": l} for l, r in p]} for n, p in nets.items()]}
    (tmp_path / "e.json").write_text(json.dumps(spec))
    runner = CliRunner()
    for engine in ("native", "klayout", "both"):
        res = runner.invoke(app, ["check", str(tmp_path / "e.json"), str(gds), "--engine", engine])
        assert res.exit_code == 3, res.output
        assert "end-of-line" in res.output
    res = runner.invoke(app, ["check", str(tmp_path / "e.json"), str(gds), "--engine", "drc"])
    assert res.exit_code == 2 and "--engine" in res.output


def test_route_check_engine(tmp_path):
    """`route --check --check-engine`: the engines as `check --engine` runs them, each
    layout's report database beside it (the KLayout engine's as .klayout.lyrdb with both)."""
    import klayout.rdb as rdb
    from typer.testing import CliRunner

    from era_route.cli import app
    tiny = ROOT / "designs" / "tiny.json"
    name = er.load_design(tiny).name
    runner = CliRunner()
    out = tmp_path / "both"
    res = runner.invoke(app, [str(tiny), "-o", str(out), "-q", "--formats", "gds,def", "--check",
                              "--check-engine", "both"])
    assert res.exit_code == 0, res.output
    for kind in ("GDS", "DEF"):
        for engine in ("native", "klayout"):
            assert f"{kind} {engine} check: OK" in res.output, res.output
            suffix = ".klayout.lyrdb" if engine == "klayout" else ".lyrdb"
            database = rdb.ReportDatabase("")
            database.load(str(out / f"{name}.{kind.lower()}{suffix}"))
            assert database.num_items() == 0
    out = tmp_path / "klayout"
    res = runner.invoke(app, [str(tiny), "-o", str(out), "-q", "--formats", "gds", "--check", "--check-engine", "klayout"])
    assert res.exit_code == 0 and "GDS check: OK" in res.output, res.output
    assert (out / f"{name}.gds.lyrdb").is_file() and not list(out.glob("*.klayout.lyrdb"))
    out = tmp_path / "bad"
    res = runner.invoke(app, [str(tiny), "-o", str(out), "--check", "--check-engine", "drc"])
    assert res.exit_code == 2 and "--check-engine" in res.output and len(res.output.strip().splitlines()) == 1
    assert not out.exists()


def test_eol_between_the_designs_pins_is_the_designs(tmp_path):
    """Two nets' pins face each other 0.3 um apart (< the EOL spacing 0.4): the design's
    doing, not the router's, so both engines report nothing while each net's wire stays
    inside its own pin in front of the other's line end; a wire of B that leaves its pin
    inside A's pin's front is the router's, and both report it."""
    a_pins = [("M1", (2.0, 4.9, 2.2, 5.1)), ("M1", (9.8, 4.9, 10.0, 5.1))]
    a_wire = ("A", "M1", (2.1, 4.9, 9.9, 5.1))  # ends inside both pins
    clean = design({"A": a_pins, "B": [("M1", (10.3, 4.9, 10.5, 5.1)), ("M1", (13.3, 4.9, 13.5, 5.1))]})
    a, b = both(clean, layout(tmp_path / "c.gds", clean, [a_wire, ("B", "M1", (10.35, 4.9, 13.4, 5.1))]))
    assert a.ok and b.ok, (a.summary(), b.summary())
    bad = design({"A": a_pins, "B": [("M1", (10.3, 4.9, 10.5, 5.1)), ("M1", (10.3, 7.8, 10.5, 8.0))]})
    a, b = both(bad, layout(tmp_path / "b.gds", bad, [a_wire, ("B", "M1", (10.3, 5.0, 10.5, 7.9))]))
    assert keys(a)["end_of_line"] == keys(b)["end_of_line"] == {("A", "B", "M1")}, (a.summary(), b.summary())
    assert differences(a, b) == []


# --------------------------------------------------------------------------- acute notch

#: ispd18_test1, net154 at inst4189 (routed DEF, Metal1): the pin A1 (0.09 um wide) and a
#: 45-degree wire's octagon over it; their union has an acute 45-degree notch at (64.055,
#: 105.1875) between the octagon's chamfer and the pin's left side. No rectangle 0.1 um wide
#: fits in the union at any angle (the widest axis-aligned square is 0.09 um; only a disc, up to
#: 0.11 um, does), so the table's 0.1 um does not apply and 0.0965 um to the cell's unconnected
#: pin A0 (an obstacle) is legal (0.06 um).
ISPD_PIN = (64.055, 105.025, 64.145, 105.27)
ISPD_DIAG = [(64.1175, 105.04), (64.005, 105.1525), (64.005, 105.1775), (64.0225, 105.195), (64.0475, 105.195),
             (64.16, 105.0825), (64.16, 105.0575), (64.1425, 105.04)]
ISPD_A0 = (63.88, 104.885, 64.32, 104.965)


def _acute_notch(tmp_path):
    from shapely.geometry import box
    table = SpacingTable(lengths=(0.0,), widths=(0.0, 0.1), spacings=((0.06,), (0.1,)))
    d = Design(
        name="top", units="um", die=(63.0, 104.0, 65.0, 106.0), grid=GridSpec(pitch=0.19, origin=(63.0, 104.0)),
        rules=Rules(wire_width=0.06, spacing=0.06, via_cost=1.0),
        layers=(Layer("M1", (10, 0), width=0.06, spacing=0.06, spacing_table=table), Layer("M2", (20, 0))),
        vias=(ViaDef("V12", (15, 0), 0.07, "M1", "M2"),),
        obstacles=(Obstacle(box(*ISPD_A0), "M1", "obstacles[0]"),),
        nets=(Net("A", (Pin(layer="M1", rect=ISPD_PIN), Pin(layer="M1", rect=(64.0725, 105.1075, 64.0925, 105.1275))),
                  path="nets[0]"),))
    ly = db.Layout()
    ly.dbu = 0.0005  # the DEF's 2000 per um
    top = ly.create_cell(d.name)
    m1 = ly.layer(10, 0)
    top.shapes(m1).insert(db.DPolygon([db.DPoint(x, y) for x, y in ISPD_DIAG])).set_property(1, "A")
    path = tmp_path / "notch.gds"
    ly.write(str(path))
    return d, path


def test_acute_notch_is_not_wide_native(tmp_path):
    d, path = _acute_notch(tmp_path)
    a = check_gds(d, path)
    assert not a.spacing and not a.opens, a.summary()


def test_acute_notch_is_not_wide_klayout(tmp_path):
    """With KLayout's default sizing (mode 2) the shrink kept a sliver of the notch's corner,
    which grown back reached 0.0965 um from A0: a false 0.1 um violation."""
    d, path = _acute_notch(tmp_path)
    b = klayout_check_gds(d, path)
    assert not b.spacing and not b.opens, b.summary()


def _octilinear_union(rng):
    """A union of 2-5 boxes and 45-degree bars on a 0.01 um grid, its vertices on 1 nm."""
    import numpy as np
    import shapely
    from shapely.geometry import LineString, box
    parts = []
    for _ in range(rng.randint(2, 5)):
        x, y = rng.randint(0, 40) * 0.01, rng.randint(0, 40) * 0.01
        if rng.random() < 0.5:
            parts.append(box(x, y, x + rng.randint(5, 25) * 0.01, y + rng.randint(5, 25) * 0.01))
        else:
            n, s, w = rng.randint(5, 30) * 0.01, rng.choice([1, -1]), rng.randint(4, 14) * 0.01
            parts.append(LineString([(x, y), (x + n, y + s * n)]).buffer(w / 2, cap_style="flat"))
    snapped = shapely.set_precision(shapely.union_all(parts), 0.001)
    return shapely.union_all([shapely.transform(snapped, lambda c: np.round(c, 3))])  # no precision grid kept


def _klayout_opening(polys, w, dbu):
    """`drc._opening` of the polygons at the KLayout engine's h, back as one Shapely geometry."""
    import shapely
    from era_route.drc import TOL, _opening
    region = db.Region()
    for p in polys:
        dp = db.DPolygon([db.DPoint(x, y) for x, y in p.exterior.coords[:-1]])
        for hole in p.interiors:
            dp.insert_hole([db.DPoint(x, y) for x, y in hole.coords[:-1]])
        region.insert(dp.to_itype(dbu))
    wide = _opening(region, round((w / 2 - TOL) / dbu))
    return shapely.union_all([shapely.Polygon([(q.x * dbu, q.y * dbu) for q in poly.each_point_hull()],
                                              [[(q.x * dbu, q.y * dbu) for q in poly.each_point_hole(k)]
                                               for k in range(poly.holes())]) for poly in wide.each()])


def test_both_engines_call_the_same_octilinear_copper_wide():
    """The native opening (`tech.wide_part`, Shapely) and the KLayout engine's (`drc._opening`)
    on 400 unions of boxes and 45-degree bars, where acute notches and corners are everywhere:
    they differ nowhere by more than a 3 nm sliver, except where the shape is within 4 nm of
    the width (the native opening at w +- 4 nm then agrees: rounding to the dbu decides).
    With each engine's former corner rule (mitres cut at 90 degrees) 40 of these 400 differed;
    now 2 do, both by rounding that the tolerance here does not absorb, so the test allows 4."""
    import random

    import numpy as np
    import shapely

    from era_route.drc import TOL
    from era_route.tech import wide_part

    def native(polys, w):
        return shapely.union_all(list(wide_part(np.array(polys, dtype=object), w, TOL)))

    def differ(a, b):
        return not a.symmetric_difference(b).buffer(-0.0015, join_style="mitre").is_empty

    bad = []
    for seed in range(400):
        rng = random.Random(seed)
        shape = _octilinear_union(rng)
        polys = list(getattr(shape, "geoms", [shape]))
        w = rng.choice([0.085, 0.105, 0.125, 0.165])
        kl = _klayout_opening(polys, w, 0.0005)
        if all(differ(native(polys, w + dw), kl) for dw in (0.0, -0.004, 0.004)):
            bad.append(seed)
    assert len(bad) <= 4, bad
