"""Tests of era_route.outputs: GDS, LEF/DEF, SVG, JSON report, atomic writes."""

from __future__ import annotations

import json
import math
import os
import struct
import xml.etree.ElementTree as ET
from pathlib import Path

import klayout.db as db
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rich.console import Console
from shapely.geometry import Polygon, box

from era_route.model import Design, GridSpec, Layer, Net, Obstacle, Pin, Rules, ViaDef
from era_route.outputs import (
    print_summary,
    report_dict,
    timings_dict,
    write_all,
    write_def,
    write_gds,
    write_lef,
    write_report,
    write_svg,
)
from era_route.outputs.atomic import atomic_path, atomic_write, temp_name
from era_route.outputs.def_lef import points_text
from era_route.outputs.gds import wire_piece
from era_route.result import NetResult, RoutingResult, Via, Wire

from defcompare import compare_def_gds, dbu, load_def, per_net_regions
from gdswires import wire_pieces

R2 = math.sqrt(2.0)
WW = 0.2  # wire width um
VIA = 0.3


def make_result() -> RoutingResult:
    design = Design(
        name="demo",
        units="um",
        die=(0.0, 0.0, 20.0, 12.0),
        grid=GridSpec(pitch=1.0, origin=(0.5, 0.5)),
        rules=Rules(wire_width=WW, spacing=0.2, via_cost=2.0),
        layers=(Layer("M1", (1, 0)), Layer("M2", (2, 0))),
        vias=(ViaDef("V1", (50, 0), VIA, "M1", "M2"),),
        obstacles=(
            Obstacle(box(14, 0, 16, 4), "M1", "obstacles[0]"),
            Obstacle(Polygon([(17, 8), (19, 8), (19, 10)]), None, "obstacles[1]"),
        ),
        nets=(
            Net("a", (Pin("M1", at=(0.5, 0.5)), Pin("M2", rect=(5.3, 4.3, 5.7, 4.7))), "nets[0]"),
            Net("b", (Pin("M1", at=(8.3, 1.2)), Pin("M1", rect=(12.3, 5.3, 12.7, 5.7))), "nets[1]"),
            Net("c", (Pin("M2", at=(1.5, 9.5)), Pin("M2", at=(18.5, 1.5))), "nets[2]"),
        ),
    )
    a = NetResult(
        "a", "routed", 2,
        wires=[Wire("M1", ((0.5, 0.5), (3.5, 0.5), (5.5, 2.5))), Wire("M2", ((5.5, 2.5), (5.5, 4.5)))],
        vias=[Via(0, 5.5, 2.5)],
        length=3 + 2 * R2 + 2, bends45=1, lower_bound=7.0, expanded=40, time_s=0.0123456789,
    )
    b = NetResult(
        "b", "routed", 2,
        wires=[
            Wire("M1", ((8.3, 1.2), (8.5, 1.5)), stub=True),
            Wire("M1", ((8.5, 1.5), (8.5, 3.5), (10.5, 5.5), (12.5, 5.5))),
        ],
        length=math.hypot(0.2, 0.3) + 2 + 2 * R2 + 2, bends45=2, lower_bound=6.0, expanded=55, time_s=0.002,
    )
    c = NetResult("c", "failed", 2, reason="no path: blocked by obstacles[1]", expanded=1000, time_s=0.5)
    return RoutingResult(design, [a, b, c], "era*", "short-first", {"load": 0.01, "route": 0.512, "write": 0.03})


@pytest.fixture()
def result() -> RoutingResult:
    return make_result()


def read(path, options=None) -> db.Layout:
    layout = db.Layout()
    if options is None:
        layout.read(str(path))
    else:
        layout.read(str(path), options)
    return layout


def shapes_on(layout: db.Layout, L: int, D: int):
    li = layout.find_layer(L, D)
    assert li is not None, f"layer {L}/{D} missing"
    return list(layout.top_cell().shapes(li).each())


def test_gds_wires_layers_properties(tmp_path, result):
    path = write_gds(result, tmp_path / "demo.gds")
    layout = read(path)
    assert layout.dbu == pytest.approx(0.001)
    assert layout.top_cell().name == "demo"
    got = {}
    paths = 0
    for L, name in ((1, "M1"), (2, "M2")):
        li = layout.find_layer(L, 0)
        for piece in wire_pieces(layout.top_cell(), li, dbu(WW)):  # asserts each piece's shape
            paths += piece.shape.is_path()
            got.setdefault((name, piece.net), []).append(sorted([piece.a, piece.b]))
    want = {}
    for nr in result.nets:
        for w in nr.wires:
            # every straight piece is its own shape (as KLayout reads the DEF, see gds.py)
            pts = [(dbu(x), dbu(y)) for x, y in w.points]
            want.setdefault((w.layer, nr.name), []).extend([sorted([a, b]) for a, b in zip(pts, pts[1:])])
    assert {k: sorted(v) for k, v in got.items()} == {k: sorted(v) for k, v in want.items()}
    assert 0 < paths < sum(len(v) for v in want.values())  # orthogonal and 45-degree pieces
    # GDS pathtype 0 (flush) is what is in the file, not just KLayout's in-memory flags
    raw = path.read_bytes()
    assert records(raw, 0x2102) == [struct.pack(">h", 0)] * paths


def records(raw: bytes, rectype: int) -> list[bytes]:
    """Payloads of all GDS records of `rectype` (record type << 8 | data type)."""
    out, i = [], 0
    while i + 4 <= len(raw):
        n, t = struct.unpack(">HH", raw[i : i + 4])
        if n < 4:
            break
        if t == rectype:
            out.append(raw[i + 4 : i + n])
        i += n
    return out


@pytest.mark.parametrize("width", [0.4, 0.07, 0.06, 0.037, 0.075, 0.101])
def test_gds_wire_pieces_are_what_klayout_reads_from_the_def(tmp_path, width):
    """`wire_piece` draws each straight piece exactly as KLayout's DEF reader draws the DEF
    wire the DEF writer writes for it (extension 0): flat orthogonal ends, octagon ends on
    45-degree pieces with their corners rounded the reader's way, for odd widths too."""
    pieces = [((2.5, 2.5), (7.5, 7.5)), ((7.5, 2.5), (2.5, 7.5)), ((12.5, 2.5), (12.5, 2.6)),
              ((15.5, 2.5), (14.5, 3.5)), ((2.5, 12.5), (9.5, 12.5)), ((3.001, 15.002), (4.001, 16.002)),
              ((5.5, 15.5), (6.5, 17.5))]
    lef = tmp_path / "t.lef"
    lef.write_text("VERSION 5.8 ;\nUNITS\n  DATABASE MICRONS 1000 ;\nEND UNITS\n"
                   f"LAYER M1\n  TYPE ROUTING ;\n  DIRECTION HORIZONTAL ;\n  PITCH 1 ;\n  WIDTH {width} ;\n"
                   "  SPACING 0.4 ;\nEND M1\nEND LIBRARY\n")
    nets = "".join(f"  - n{k}\n    + ROUTED M1 {points_text(piece)[0]} ;\n" for k, piece in enumerate(pieces))
    (tmp_path / "t.def").write_text(
        "VERSION 5.8 ;\nDIVIDERCHAR \"/\" ;\nBUSBITCHARS \"[]\" ;\nDESIGN t ;\n"
        "UNITS DISTANCE MICRONS 1000 ;\nDIEAREA ( 0 0 ) ( 20000 20000 ) ;\n"
        f"NETS {len(pieces)} ;\n{nets}END NETS\nEND DESIGN\n")
    layout = load_def(tmp_path / "t.def", lef)
    read = per_net_regions(layout, layout.find_layer(db.LayerInfo("M1")))
    for k, (a, b) in enumerate(pieces):
        piece = wire_piece(a, b, width)
        assert isinstance(piece, db.Path) == (k in (2, 4))  # the orthogonal ones are paths
        mine = db.Region(piece.polygon() if k in (2, 4) else piece)
        assert (mine ^ read[f"n{k}"]).is_empty(), (k, width, mine, read[f"n{k}"])


def test_gds_obstacles_boxes_where_rectangles():
    """Obstacles go to the GDS as boxes where they are axis-aligned rectangles (found all at
    once) and as polygons otherwise, each the same dbu shape as the vertex-by-vertex rounding
    of `_polygon`: rectangles with coordinates off the nanometre, a rotated square (5
    coordinates, not its box), a triangle, an L, a rectangle with a hole."""
    from shapely.geometry import Polygon as P

    from era_route.outputs.gds import _obstacle_shapes, _polygon

    polys = [box(0.1234, 0.5, 2.0006, 1.0), box(-1.0, -2.0, 3.0, 4.5), P([(0, 1), (1, 0), (2, 1), (1, 2)]),
             P([(0, 0), (1, 0), (0, 1)]), P([(0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)]),
             box(0, 0, 3, 3).difference(box(1, 1, 2, 2)), box(5.0000004, 5.0, 6.0000006, 7.0)]
    got = _obstacle_shapes(polys)
    assert [isinstance(g, db.Box) for g in got] == [True, True, False, False, False, False, True]
    for g, p in zip(got, polys):
        assert (db.Region(g) ^ db.Region(_polygon(p))).is_empty(), (g, p.wkt)
    assert _obstacle_shapes([]) == []


def test_svg_obstacle_paths_as_ring_by_ring():
    """The SVG's obstacle paths, built for all obstacles at once, are the ring-by-ring text
    (exterior, then each hole; no closing point; numbers as `_n`)."""
    from shapely.geometry import Polygon as P

    from era_route.outputs.svg import _n, _obstacle_paths

    def one(poly):
        rings = [poly.exterior] + list(poly.interiors)
        return " ".join("M" + " L".join(f"{_n(x)},{_n(y)}" for x, y in list(r.coords)[:-1]) + " Z"
                        for r in rings)

    polys = [box(0.1234, 0.5, 2.0006, 1.0), P([(0, 1), (1, 0), (2, 1), (1, 2)]), box(0, 0, 3, 3).difference(box(1, 1, 2, 2)),
             P([(0, 0), (10, 0), (10, 10), (0, 10)], [[(1, 1), (2, 1), (2, 2)], [(5, 5), (6, 5), (6, 6), (5, 6)]]),
             box(-1e-5, 0, 1, 1)]
    assert _obstacle_paths(polys) == [one(p) for p in polys]
    assert _obstacle_paths(polys)[3] == "M0,0 L10,0 L10,10 L0,10 Z M1,1 L2,1 L2,2 Z M5,5 L6,5 L6,6 L5,6 Z"
    assert _obstacle_paths([]) == []


def test_gds_vias_pins_obstacles_die_labels(tmp_path, result):
    layout = read(write_gds(result, tmp_path / "demo.gds"))
    vias = shapes_on(layout, 50, 0)
    assert [(s.box, s.property(1)) for s in vias] == [(db.Box(5350, 2350, 5650, 2650), "a")]
    pins1 = sorted((s.box.center().x, s.box.center().y, s.box.width(), s.property(1)) for s in shapes_on(layout, 1, 1))
    assert pins1 == [(500, 500, 200, "a"), (8300, 1200, 200, "b"), (12500, 5500, 400, "b")]
    pins2 = sorted((s.box.center().x, s.box.center().y, s.property(1)) for s in shapes_on(layout, 2, 1))
    assert pins2 == [(1500, 9500, "c"), (5500, 4500, "a"), (18400 + 100, 1500, "c")]
    # obstacles: M1 gets both, M2 only the layer-less one
    area = lambda L: sum(s.polygon.area() for s in shapes_on(layout, L, 2))  # noqa: E731
    assert area(1) == 2000 * 4000 + 2000 * 2000 // 2
    assert area(2) == 2000 * 2000 // 2
    assert [s.box for s in shapes_on(layout, 0, 0)] == [db.Box(0, 0, 20000, 12000)]
    texts = sorted(
        (s.text_string, s.text_pos.x, s.text_pos.y, L)
        for L in (1, 2) for s in shapes_on(layout, L, 0) if s.is_text()
    )
    assert texts == [("a", 500, 500, 1), ("b", 8300, 1200, 1), ("c", 1500, 9500, 2)]


def test_gds_no_timestamp(tmp_path, result):
    raw = write_gds(result, tmp_path / "demo.gds").read_bytes()
    bgnlib = records(raw, 0x0102)
    assert bgnlib and all(r == bytes(24) for r in bgnlib + records(raw, 0x0502))


def test_byte_identical_rerun(tmp_path, result):
    d1 = write_all(result, tmp_path / "one")
    d2 = write_all(make_result(), tmp_path / "two")
    assert set(d1) == {"gds", "lyp", "def", "lef", "json", "timings", "svg"}
    for fmt in ("gds", "lyp", "def", "lef", "json", "svg"):  # timings.json holds wall-clock times
        assert d1[fmt].read_bytes() == d2[fmt].read_bytes(), fmt
    assert d1["gds"].name == "demo.gds" and d1["json"].name == "demo.report.json"
    assert d1["timings"].name == "demo.timings.json"
    assert "time_s" not in d1["json"].read_text()
    assert not [p for p in (tmp_path / "one").iterdir() if p.name.startswith(".")]


# ---------------------------------------------------------------- DEF / LEF


def test_def_lef_load_and_match_gds(tmp_path, result):
    files = write_all(result, tmp_path)
    gds = read(files["gds"])
    layout = load_def(files["def"], files["lef"])
    assert layout.top_cell().name == "demo"
    assert compare_def_gds(result, layout, gds) == []
    # the KLayout DEF reader keeps the net name as property 1, and places the via cell
    names = sorted(c.name for c in layout.each_cell())
    assert names == ["VIA_V1", "demo"]
    inst = list(layout.top_cell().each_inst())
    assert [(i.cell.name, i.trans.disp.x, i.trans.disp.y) for i in inst] == [("VIA_V1", 5500, 2500)]
    # the via cell has the square on M1, the cut and M2
    via_cell = layout.cell("VIA_V1")
    for lname in ("M1", "V1_CUT", "M2"):
        li = layout.find_layer(db.LayerInfo(lname))
        assert [s.box for s in via_cell.shapes(li).each()] == [db.Box(-150, -150, 150, 150)], lname


@pytest.mark.parametrize(
    "old,new",
    [
        ("( 10500 5500 0 )", "( 10500 5600 0 )"),  # wrong coordinate
        ("NEW M2 ( 5500 2500 0 ) ( * 4500 0 )", "NEW M1 ( 5500 2500 0 ) ( * 4500 0 )"),  # wrong layer
        ("( 3500 * 0 ) ( 5500 2500 0 )", "( 3500 * 0 )"),  # missing 45-degree segment
        ("( 8300 1200 0 ) ( 8500 1500 0 )\n      NEW M1 ", ""),  # missing stub
        ("( 5500 2500 ) V1", "( 5600 2500 ) V1"),  # via moved
        ("( 500 500 0 )", "( 505 500 0 )"),  # an end point 5 nm off
    ],
)
def test_def_gds_comparison_catches_errors(tmp_path, result, old, new):
    files = write_all(result, tmp_path, formats=("gds", "def"))
    text = files["def"].read_text()
    assert old in text
    bad = tmp_path / "bad.def"
    bad.write_text(text.replace(old, new, 1))
    assert compare_def_gds(result, load_def(bad, files["lef"]), read(files["gds"])) != []


STEPS = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)]


@st.composite
def random_routes(draw):
    """1-4 nets, each 1-3 octilinear polylines on random layers, on a 0.125 um grid
    (odd multiples of 62.5 nm: exercises the nanometre rounding shared by GDS and DEF)."""
    pitch = 0.125
    nets = []
    for k in range(draw(st.integers(1, 4))):
        wires = []
        for _ in range(draw(st.integers(1, 3))):
            x, y = draw(st.integers(8, 150)), draw(st.integers(8, 150))
            pts = [(x, y)]
            last = None
            for _ in range(draw(st.integers(1, 5))):
                # turns of 45 or 90 degrees (collinear points are merged). A shortest octile
                # path never turns by 135 degrees, and KLayout polygonises such an acute join
                # of a round path between short segments with a notch on the inner side.
                ok = [s for s in STEPS if last is None or (s != last and s[0] * last[0] + s[1] * last[1] >= 0)]
                dx, dy = draw(st.sampled_from(ok))
                n = draw(st.integers(1, 6))
                x, y = x + dx * n, y + dy * n
                pts.append((x, y))
                last = (dx, dy)
            wires.append(Wire(draw(st.sampled_from(["M1", "M2"])), tuple((px * pitch, py * pitch) for px, py in pts)))
        nets.append((f"n{k}", wires))
    return nets


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(routes=random_routes())
def test_def_matches_gds_random(tmp_path_factory, routes):
    base = make_result()
    nets = [NetResult(name, "routed", 2, wires=wires) for name, wires in routes]
    res = RoutingResult(base.design, nets, "era*", "given")
    out = tmp_path_factory.mktemp("rand")
    files = write_all(res, out, formats=("gds", "def"))
    assert compare_def_gds(res, load_def(files["def"], files["lef"]), read(files["gds"])) == []


def test_lef_def_text(tmp_path, result):
    lef = write_lef(result.design, tmp_path / "t.lef").read_text()
    assert "DATABASE MICRONS 1000 ;" in lef and "MANUFACTURINGGRID 0.001 ;" in lef
    assert lef.index("LAYER M1") < lef.index("LAYER V1_CUT") < lef.index("LAYER M2")
    assert "DIRECTION HORIZONTAL" in lef and "DIRECTION VERTICAL" in lef
    assert "VIA V1 DEFAULT" in lef and lef.count("RECT -0.15 -0.15 0.15 0.15 ;") == 3
    d = write_def(result, tmp_path / "t.def").read_text()
    assert "UNITS DISTANCE MICRONS 1000 ;" in d and "DIEAREA ( 0 0 ) ( 20000 12000 ) ;" in d
    assert "NETS 3 ;" in d and "  - c ;\n" in d  # failed net: no routing
    assert "+ ROUTED M1 ( 500 500 0 ) ( 3500 * 0 ) ( 5500 2500 0 )" in d
    assert d.endswith("END DESIGN\n")


# ---------------------------------------------------------------- SVG


def test_svg(tmp_path, result):
    path = write_svg(result, tmp_path / "demo.svg")
    root = ET.parse(path).getroot()
    ns = {"s": "http://www.w3.org/2000/svg"}
    vb = [float(v) for v in root.get("viewBox").split()]
    assert vb[0] < 0 and vb[0] + vb[2] > 20 and vb[1] + vb[3] > 12
    flip = [g for g in root.iter("{http://www.w3.org/2000/svg}g") if g.get("transform")]
    assert flip[0].get("transform") == "matrix(1 0 0 -1 0 12)"
    lines = root.findall(".//s:polyline", ns)
    assert len(lines) == 4
    m1 = root.find(".//s:g[@id='wires-M1']", ns)
    m2 = root.find(".//s:g[@id='wires-M2']", ns)
    assert m1.get("stroke-width") == "0.2" and m1.get("stroke-linecap") == "round"
    assert m2.get("stroke-dasharray") and not m1.get("stroke-dasharray")
    assert len(root.findall(".//s:g[@id='vias']/s:rect", ns)) == 1
    colours = {pl.get("stroke") for pl in lines}
    assert len(colours) == 2  # nets a and b
    assert "demo" in root.find("s:text", ns).text


# ---------------------------------------------------------------- report


def test_report(tmp_path, result):
    rep = report_dict(result, timings=True)
    assert list(rep) == ["design", "units", "algorithm", "order", "seed", "cleanup", "totals", "ripup", "repair",
                         "failed", "expansions", "timings", "route_phases", "nets"]
    t = rep["totals"]
    assert (t["nets"], t["routed"], t["failed"], t["vias"], t["expanded"]) == (3, 2, 1, 1, 1095)
    assert t["rule_problems"] == 0 and [n["problems"] for n in rep["nets"]] == [0, 0, 0]
    assert rep["repair"]["enabled"] is False and rep["repair"]["stopped"] == "off"
    assert t["length_um"] == round(result.total_length, 6)
    assert rep["failed"] == [{"name": "c", "reason": "no path: blocked by obstacles[1]", "blocked_by": []}]
    a = rep["nets"][0]
    assert a["name"] == "a" and a["vias"] == 1 and a["bends45"] == 1 and a["time_s"] == 0.012346
    assert a["ratio"] == round((5 + 2 * R2) / 7.0, 6)
    assert rep["nets"][2]["ratio"] is None and rep["nets"][2]["status"] == "failed"
    assert rep["timings"] == {"load": 0.01, "route": 0.512, "write": 0.03}
    text = write_report(result, tmp_path / "r.json", timings=True).read_text()
    assert text.endswith("}\n") and json.loads(text) == rep
    quiet = report_dict(result)  # the default: reproducible, no wall-clock times
    assert "timings" not in quiet and "time_s" not in quiet["nets"][0] and "time_s" not in quiet["totals"]
    assert json.loads(write_report(result, tmp_path / "q.json").read_text()) == quiet
    times = timings_dict(result)
    assert times["phases"] == {"load": 0.01, "route": 0.512, "write": 0.03}
    assert times["nets"]["a"] == 0.012346 and list(times["nets"]) == ["a", "b", "c"]


def test_print_summary_truncates(result):
    big = make_result()
    template = big.nets[0]
    big.nets = [
        NetResult(f"n{i}", "routed", 2, wires=template.wires, length=1.0, lower_bound=1.0) for i in range(60)
    ] + [big.nets[2]]
    console = Console(record=True, width=140)
    print_summary(big, console)
    out = console.export_text()
    assert "n49" in out and "n50 " not in out and "... 11 more" in out
    assert "no path: blocked by obstacles[1]" in out and "route 0.512 s" in out
    console = Console(record=True, width=140)
    print_summary(result, console)
    assert "2/3 nets routed" in console.export_text()


# ---------------------------------------------------------------- atomic writes


def test_atomic_write_replaces(tmp_path):
    target = tmp_path / "x.txt"
    target.write_text("old")
    atomic_write(target, "new\n")
    assert target.read_text() == "new\n"
    atomic_write(target, b"\x00\x01")
    assert target.read_bytes() == b"\x00\x01"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.txt"]


def test_atomic_failure_keeps_target(tmp_path):
    target = tmp_path / "x.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            assert tmp.parent == tmp_path and tmp.name == f".x.txt.tmp-{os.getpid()}"
            tmp.write_text("half-writ")
            raise RuntimeError("disk full")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.txt"]
    assert not temp_name(target).exists()


def test_writer_failure_keeps_target(tmp_path, result, monkeypatch):
    target = tmp_path / "demo.gds"
    target.write_bytes(b"previous")

    def boom(self, *args, **kwargs):
        Path(args[0]).write_bytes(b"partial")
        raise RuntimeError("crash mid-write")

    monkeypatch.setattr(db.Layout, "write", boom)
    with pytest.raises(RuntimeError):
        write_gds(result, target)
    assert target.read_bytes() == b"previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demo.gds"]


def test_write_all_formats(tmp_path, result):
    files = write_all(result, tmp_path / "sub" / "dir", formats=("json",))
    assert list(files) == ["json", "timings"] and files["json"].exists() and files["timings"].exists()
    with pytest.raises(ValueError):
        write_all(result, tmp_path, formats=("pdf",))
