"""Obstacles (and label pins) from a GDS/OASIS layout: `obstacles_from` in design.json.

Every layout here is written by the test itself with KLayout, in tmp_path. The oracle for
the geometry is the same polygons given inline (`obstacles`), computed here by hand (the
instance transformations applied with plain arithmetic), so the loader's flattening,
merging and unit handling are checked against an independent statement of the result.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import klayout.db as db
import numpy as np
import pytest
from shapely.affinity import translate
from shapely.geometry import Polygon, box
from typer.testing import CliRunner

import era_route as er
from era_route.cli import app
from era_route.design import load_design
from era_route.errors import DesignError
from era_route.model import Obstacle
from era_route.raster import rasterise

ROOT = Path(__file__).resolve().parent.parent
UM = 1000  # dbu per um in most layouts here

# BLOCK's shapes, in um, in BLOCK's own frame
L_SHAPE = [(0, 0), (6, 0), (6, 2), (2, 2), (2, 5), (0, 5)]  # non-rectangular, asymmetric
CHAMFER = [(8, 0), (11, 0), (13, 2), (13, 5), (8, 5)]  # one 45-degree edge
PAD = (3, 3, 5, 5)


def _pts(coords, upm=UM):
    return [db.Point(round(x * upm), round(y * upm)) for x, y in coords]


def write_layout(path: Path, fmt: str = "GDS2", dbu: float = 0.001) -> Path:
    """TOP: BLOCK placed as is at (10, 10), rotated 90 degrees at (40, 10), mirrored at
    (10, 40); a 2 x 1 array of CHIP (a 1 um square on 3/0) at (30, 30) pitch 3 um, and CHIP
    magnified 2x at (60, 10); two
    overlapping boxes on 2/0 (merged into one L); a frame with a hole on 2/0."""
    upm = round(1 / dbu)
    ly = db.Layout()
    ly.dbu = dbu
    l1, l2, l3 = (ly.layer(db.LayerInfo(n, 0)) for n in (1, 2, 3))
    top = ly.create_cell("TOP")
    block = ly.create_cell("BLOCK")
    chip = ly.create_cell("CHIP")
    block.shapes(l1).insert(db.Polygon(_pts(L_SHAPE, upm)))
    block.shapes(l1).insert(db.Polygon(_pts(CHAMFER, upm)))
    chip.shapes(l3).insert(db.Box(0, 0, upm, upm))
    for rot, mirror, x, y in ((0, False, 10, 10), (1, False, 40, 10), (0, True, 10, 40)):
        top.insert(db.CellInstArray(block.cell_index(), db.Trans(rot, mirror, db.Vector(x * upm, y * upm))))
    top.insert(db.CellInstArray(chip.cell_index(), db.Trans(db.Vector(30 * upm, 30 * upm)),
                                db.Vector(3 * upm, 0), db.Vector(0, upm), 2, 1))
    top.insert(db.CellInstArray(chip.cell_index(), db.ICplxTrans(2.0, 0.0, False, 60 * upm, 10 * upm)))
    top.shapes(l2).insert(db.Box(50 * upm, 40 * upm, 56 * upm, 42 * upm))
    top.shapes(l2).insert(db.Box(54 * upm, 40 * upm, 56 * upm, 48 * upm))
    frame = db.Polygon(_pts([(20, 50), (30, 50), (30, 58), (20, 58)], upm))
    frame.insert_hole(_pts([(22, 52), (28, 52), (28, 56), (22, 56)], upm))
    top.shapes(l2).insert(frame)
    opt = db.SaveLayoutOptions()
    opt.format = fmt
    if fmt == "GDS2":
        opt.gds2_write_timestamps = False
    ly.write(str(path), opt)
    return path


def _tf(coords, rot, mirror, dx, dy):
    """KLayout's Trans(rot, mirror, (dx, dy)) on (x, y): mirror in x first, then rotate."""
    out = []
    for x, y in coords:
        if mirror:
            y = -y
        for _ in range(rot):
            x, y = -y, x
        out.append((x + dx, y + dy))
    return out


def expected_obstacles() -> list[tuple[Polygon, str | None]]:
    """The flattened, merged geometry of `write_layout`, by hand (um)."""
    out = []
    for rot, mirror, x, y in ((0, False, 10, 10), (1, False, 40, 10), (0, True, 10, 40)):
        for shape in (L_SHAPE, CHAMFER):
            out.append((Polygon(_tf(shape, rot, mirror, x, y)), "M1"))
    out.append((box(50, 40, 56, 42).union(box(54, 40, 56, 48)), "M2"))
    out.append((Polygon([(20, 50), (30, 50), (30, 58), (20, 58)],
                        [[(22, 52), (28, 52), (28, 56), (22, 56)]]), "M2"))
    out += [(box(30, 30, 31, 31), None), (box(33, 30, 34, 31), None), (box(60, 10, 62, 12), None)]
    return out


def design_dict(**obstacles_from) -> dict:
    spec = {"file": "lay.gds", "layers": {"1/0": "M1", "2/0": "M2", "3/0": "*"}}
    spec.update(obstacles_from)
    return {
        "name": "fromgds",
        "die": [0, 0, 70, 70],
        "grid": {"pitch": 1.0},
        "rules": {"wire_width": 0.4, "spacing": 0.4},
        "layers": [{"name": "M1", "gds": [10, 0]}, {"name": "M2", "gds": [20, 0]}],
        "obstacles_from": spec,
        "nets": [
            {"name": "a", "pins": [{"at": [2.5, 2.5]}, {"at": [66.5, 66.5], "layer": "M2"}]},
            {"name": "b", "pins": [{"at": [2.5, 66.5]}, {"at": [66.5, 2.5]}]},
            {"name": "c", "pins": [{"at": [25.5, 54.5], "layer": "M2"}, {"at": [35.5, 45.5]}]},
        ],
    }


def save_design(directory: Path, d: dict, name: str = "design.json") -> Path:
    p = directory / name
    p.write_text(json.dumps(d))
    return p


def inline_twin(d: dict) -> er.Design:
    """The same design with the expected polygons given inline instead of the layout."""
    twin = copy.deepcopy(d)
    del twin["obstacles_from"]
    twin["obstacles"] = [{"polygon": [list(c) for c in poly.exterior.coords], "layer": layer}
                         for poly, layer in expected_obstacles() if not poly.interiors]
    loaded = load_design(twin)
    holes = [poly for poly, _ in expected_obstacles() if poly.interiors]  # JSON has no holes
    extra = tuple(Obstacle(polygon=p, layer="M2", path="hole") for p in holes)
    return dataclasses.replace(loaded, obstacles=loaded.obstacles + extra)


def _same_geometry(got, want) -> None:
    """Obstacles equal as sets of (polygon, layer), polygons compared as point sets."""
    assert len(got) == len(want), (len(got), len(want))
    left = list(want)
    for ob in got:
        match = [k for k, (p, layer) in enumerate(left)
                 if layer == ob.layer and p.symmetric_difference(ob.polygon).area < 1e-12]
        assert match, f"{ob.path} {ob.polygon.wkt} on {ob.layer} is not expected"
        left.pop(match[0])


# --------------------------------------------------------------------------- geometry


@pytest.mark.parametrize("fmt,suffix", [("GDS2", "gds"), ("OASIS", "oas")])
def test_flattened_merged_polygons(tmp_path, fmt, suffix):
    write_layout(tmp_path / f"lay.{suffix}", fmt)
    d = design_dict(file=f"lay.{suffix}")
    design = load_design(save_design(tmp_path, d))
    _same_geometry(design.obstacles, expected_obstacles())
    paths = [ob.path for ob in design.obstacles]
    assert len(set(paths)) == len(paths)
    assert paths[0] == "obstacles_from[1/0]#0" and "obstacles_from[3/0]#1" in paths
    ring = [ob for ob in design.obstacles if ob.polygon.interiors]
    assert len(ring) == 1 and ring[0].path.startswith("obstacles_from[2/0]#")


@pytest.mark.parametrize("fmt,suffix", [("GDS2", "gds"), ("OASIS", "oas")])
def test_raster_equals_inline_polygons(tmp_path, fmt, suffix):
    write_layout(tmp_path / f"lay.{suffix}", fmt)
    d = design_dict(file=f"lay.{suffix}")
    design = load_design(save_design(tmp_path, d))
    twin = inline_twin(d)
    a, b = rasterise(design), rasterise(twin)
    assert a.blocked.any() and (a.forbidden & 0xFF).any()
    assert np.array_equal(a.blocked, b.blocked)
    assert np.array_equal(a.forbidden, b.forbidden)
    # the hole of the frame on M2 is free, its rim is not; M1 there is untouched
    g = a.grid
    r, c = g.nearest(25.5, 54.5)
    assert not a.blocked[1, r, c] and not a.blocked[0, r, c]
    assert a.blocked[(1, *g.nearest(21.5, 54.5))] and not a.blocked[(0, *g.nearest(21.5, 54.5))]


def test_gds_and_oasis_agree(tmp_path):
    write_layout(tmp_path / "lay.gds", "GDS2")
    write_layout(tmp_path / "lay.oas", "OASIS")
    a = load_design(save_design(tmp_path, design_dict(file="lay.gds"), "a.json"))
    b = load_design(save_design(tmp_path, design_dict(file="lay.oas"), "b.json"))
    assert [(o.path, o.layer) for o in a.obstacles] == [(o.path, o.layer) for o in b.obstacles]
    assert all(p.polygon.equals_exact(q.polygon, 0.0) for p, q in zip(a.obstacles, b.obstacles))


@pytest.mark.parametrize("dbu", [0.0005, 0.01])
def test_database_unit_is_respected(tmp_path, dbu):
    write_layout(tmp_path / "lay.gds", dbu=dbu)
    design = load_design(save_design(tmp_path, design_dict()))
    _same_geometry(design.obstacles, expected_obstacles())


def test_offset_in_design_units(tmp_path):
    write_layout(tmp_path / "lay.gds")
    d = design_dict(offset=[1000, -1000])
    d["units"] = "nm"
    for key in ("die",):
        d[key] = [v * 1000 for v in d[key]]
    d["grid"] = {"pitch": 1000}
    d["rules"] = {"wire_width": 400, "spacing": 400}
    for net in d["nets"]:
        for pin in net["pins"]:
            pin["at"] = [v * 1000 for v in pin["at"]]
    design = load_design(save_design(tmp_path, d))
    _same_geometry(design.obstacles, [(translate(p, 1.0, -1.0), layer) for p, layer in expected_obstacles()])


def test_one_top_cell_needs_no_name_and_subcell_can_be_chosen(tmp_path):
    write_layout(tmp_path / "lay.gds")
    d = design_dict()
    assert "cell" not in d["obstacles_from"]
    assert len(load_design(save_design(tmp_path, d)).obstacles) == len(expected_obstacles())
    d = design_dict(cell="BLOCK", layers={"1/0": "M1"})
    design = load_design(save_design(tmp_path, d))
    _same_geometry(design.obstacles, [(Polygon(L_SHAPE), "M1"), (Polygon(CHAMFER), "M1")])


def test_routes_and_checks_clean(tmp_path):
    write_layout(tmp_path / "lay.gds")
    src = save_design(tmp_path, design_dict())
    before = (src.read_bytes(), (tmp_path / "lay.gds").read_bytes())
    design = load_design(src)
    result = er.route(design)
    assert not result.failed, [(n.name, n.reason) for n in result.failed]
    files = er.write_all(result, tmp_path / "out", ["gds"])
    report = er.check_gds(design, files["gds"])
    assert report.ok, report.summary()
    assert report.stats["obstacle_pieces"] >= len(design.obstacles)
    assert (src.read_bytes(), (tmp_path / "lay.gds").read_bytes()) == before


def test_relative_to_design_folder_or_cwd(tmp_path, monkeypatch):
    (tmp_path / "sub").mkdir()
    write_layout(tmp_path / "sub" / "lay.gds")
    d = design_dict(file="sub/lay.gds")
    n = len(load_design(save_design(tmp_path, d)).obstacles)
    other = tmp_path / "elsewhere"
    other.mkdir()
    monkeypatch.chdir(other)  # a file path: relative to the design file, not the cwd
    assert len(load_design(tmp_path / "design.json").obstacles) == n
    monkeypatch.chdir(tmp_path)  # a dict: relative to the cwd
    assert len(load_design(d).obstacles) == n


# --------------------------------------------------------------------------- label pins


def label_layout(path: Path, extra_texts=()) -> Path:
    ly = db.Layout()
    ly.dbu = 0.001
    l1, l2 = ly.layer(db.LayerInfo(1, 0)), ly.layer(db.LayerInfo(2, 0))
    top = ly.create_cell("TOP")
    top.shapes(l1).insert(db.Box(2 * UM, 2 * UM, 4 * UM, 4 * UM))  # pad P1
    top.shapes(l1).insert(db.Text("P1", db.Trans(db.Vector(3 * UM, 3 * UM))))
    # pad P2 touches a block on the same layer: the pad is cut out, the block stays
    top.shapes(l1).insert(db.Box(30 * UM, 10 * UM, 32 * UM, 12 * UM))
    top.shapes(l1).insert(db.Box(32 * UM, 5 * UM, 36 * UM, 17 * UM))
    top.shapes(l1).insert(db.Text("P2", db.Trans(db.Vector(31 * UM, 11 * UM))))
    top.shapes(l2).insert(db.Box(20 * UM, 20 * UM, 22 * UM, 22 * UM))  # pad Q on 2/0
    top.shapes(l2).insert(db.Text("Q", db.Trans(db.Vector(21 * UM, 21 * UM))))
    top.shapes(l1).insert(db.Polygon(_pts([(10, 30), (14, 30), (14, 34), (12, 34), (12, 32), (10, 32)])))
    top.shapes(l1).insert(db.Text("LSHAPE", db.Trans(db.Vector(11 * UM, 31 * UM))))
    top.shapes(l1).insert(db.Text("NOTHING", db.Trans(db.Vector(25 * UM, 35 * UM))))
    for s, (x, y) in extra_texts:
        top.shapes(l1).insert(db.Text(s, db.Trans(db.Vector(x * UM, y * UM))))
    opt = db.SaveLayoutOptions()
    opt.gds2_write_timestamps = False
    ly.write(str(path), opt)
    return path


def label_design(pins) -> dict:
    return {
        "name": "labels",
        "die": [0, 0, 40, 40],
        "grid": {"pitch": 1.0},
        "rules": {"wire_width": 0.4, "spacing": 0.4},
        "layers": [{"name": "M1", "gds": [10, 0]}, {"name": "M2", "gds": [20, 0]}],
        "obstacles_from": {"file": "lab.gds", "layers": {"1/0": "M1", "2/0": "M2"}},
        "nets": [{"name": "n", "pins": pins}],
    }


def test_label_pins_take_the_shape_under_the_text(tmp_path):
    label_layout(tmp_path / "lab.gds")
    d = label_design([{"label": "P1"}, {"label": "P2"}, {"label": "Q", "layer": "M2"}])
    design = load_design(save_design(tmp_path, d))
    pins = design.nets[0].pins
    assert [(p.layer, p.rect, p.path) for p in pins] == [
        ("M1", (2.0, 2.0, 4.0, 4.0), "nets[0].pins[0]"),
        ("M1", (30.0, 10.0, 32.0, 12.0), "nets[0].pins[1]"),
        ("M2", (20.0, 20.0, 22.0, 22.0), "nets[0].pins[2]")]
    # the pads are not obstacles; the block P2 touches, and the L-shape, are
    got = {ob.layer: [] for ob in design.obstacles}
    for ob in design.obstacles:
        got[ob.layer].append(ob.polygon)
    m1 = got["M1"]
    assert len(m1) == 2 and "M2" not in got
    assert any(p.equals(box(32, 5, 36, 17)) for p in m1)
    for pin in pins:
        assert all(box(*pin.rect).intersection(p).area == 0 for p in m1)
    result = er.route(design)
    assert not result.failed, [n.reason for n in result.failed]
    files = er.write_all(result, tmp_path / "out", ["gds"])
    report = er.check_gds(design, files["gds"])
    assert report.ok, report.summary()


@pytest.mark.parametrize("pin,fragment", [
    ({"label": "NONE"}, "no text 'NONE'"),
    ({"label": "Q"}, "no text 'Q'"),  # Q is on 2/0, mapped to M2, not to the default M1
    ({"label": "P1", "layer": "M2"}, "no text 'P1'"),
    ({"label": "LSHAPE"}, "not a rectangle"),
    ({"label": "NOTHING"}, "no shape under the text 'NOTHING'"),
    ({"label": "TWICE"}, "occurs 2 times"),
    ({"label": 5}, "expected a text label"),
    ({"label": "P1", "at": [1, 1]}, "exactly one of 'at', 'rect' or 'label'"),
])
def test_label_pin_errors(tmp_path, pin, fragment):
    label_layout(tmp_path / "lab.gds", extra_texts=[("TWICE", (3, 3)), ("TWICE", (31, 11))])
    d = label_design([{"label": "P1"}, pin])
    with pytest.raises(DesignError) as exc:
        load_design(save_design(tmp_path, d))
    want = "nets[0].pins[1]" if "at" in pin else "nets[0].pins[1].label"
    assert exc.value.path == want, str(exc.value)
    assert fragment in exc.value.message, str(exc.value)


def test_label_pin_without_layout():
    d = {"name": "t", "die": [0, 0, 10, 10], "grid": {"pitch": 1.0},
         "rules": {"wire_width": 0.4, "spacing": 0.4},
         "nets": [{"name": "n", "pins": [{"label": "A"}, {"at": [5.5, 5.5]}]}]}
    with pytest.raises(DesignError) as exc:
        load_design(d)
    assert exc.value.path == "nets[0].pins[0].label" and "obstacles_from" in exc.value.message


def test_label_pin_on_unmapped_layer(tmp_path):
    label_layout(tmp_path / "lab.gds")
    d = label_design([{"label": "P1"}, {"label": "Q", "layer": "M2"}])
    d["obstacles_from"]["layers"] = {"1/0": "M1"}
    with pytest.raises(DesignError) as exc:
        load_design(save_design(tmp_path, d))
    assert exc.value.path == "nets[0].pins[1].label" and "mapped to M2" in exc.value.message


# --------------------------------------------------------------------------- errors


def _spec_error(tmp_path, **changes):
    write_layout(tmp_path / "lay.gds")
    two_tops = tmp_path / "two.gds"
    if not two_tops.exists():
        ly = db.Layout()
        for name in ("A", "B"):
            ly.create_cell(name).shapes(ly.layer(1, 0)).insert(db.Box(0, 0, 1000, 1000))
        ly.write(str(two_tops))
    (tmp_path / "junk.gds").write_bytes(b"this is not a layout\n" * 4)
    (tmp_path / "adir.gds").mkdir(exist_ok=True)
    d = design_dict()
    for key, value in changes.items():
        if value is KeyError:
            del d["obstacles_from"][key]
        else:
            d["obstacles_from"][key] = value
    with pytest.raises(DesignError) as exc:
        load_design(save_design(tmp_path, d))
    return exc.value


@pytest.mark.parametrize("changes,path,fragment", [
    ({"file": "missing.gds"}, "obstacles_from.file", "layout file not found"),
    ({"file": "junk.gds"}, "obstacles_from.file", "cannot read"),
    ({"file": "adir.gds"}, "obstacles_from.file", "is a directory"),
    ({"file": ""}, "obstacles_from.file", "empty"),
    ({"file": 3}, "obstacles_from.file", "expected a layout file name"),
    ({"file": KeyError}, "obstacles_from.file", "required"),
    ({"cell": "NOPE"}, "obstacles_from.cell", "no cell 'NOPE'"),
    ({"cell": "BLOK"}, "obstacles_from.cell", "did you mean 'BLOCK'"),
    ({"file": "two.gds"}, "obstacles_from.cell", "2 top cells (A, B)"),
    ({"layers": {"1/x": "M1"}}, "obstacles_from.layers.1/x", "LAYER/DATATYPE"),
    ({"layers": {"1": "M1"}}, "obstacles_from.layers.1", "LAYER/DATATYPE"),
    ({"layers": {"70000/0": "M1"}}, "obstacles_from.layers.70000/0", "0..65535"),
    ({"layers": {"1/0": "M9"}}, "obstacles_from.layers.1/0", "unknown layer 'M9'"),
    ({"layers": {"1/0": 1}}, "obstacles_from.layers.1/0", "a layer name"),
    ({"layers": {"1/0": "M1", "01/0": "M2"}}, "obstacles_from.layers.01/0", "also given"),
    ({"layers": {"1/0": "M1", "7/0": "M2"}}, "obstacles_from.layers.7/0", "no shapes"),
    ({"layers": {}}, "obstacles_from.layers", "at least one"),
    ({"layers": ["1/0"]}, "obstacles_from.layers", "expected an object"),
    ({"offset": [1]}, "obstacles_from.offset", "point"),
    ({"offset": [3e6, 0]}, "obstacles_from.offset", "can hold"),
    ({"offset": [0, -1e300]}, "obstacles_from.offset", "can hold"),
    ({"colour": "red"}, "obstacles_from.colour", "allowed keys"),
])
def test_obstacles_from_errors(tmp_path, changes, path, fragment):
    err = _spec_error(tmp_path, **changes)
    assert err.path == path, str(err)
    assert fragment in err.message, str(err)
    assert "\n" not in str(err)


def test_not_an_object():
    d = design_dict()
    d["obstacles_from"] = "lay.gds"
    with pytest.raises(DesignError) as exc:
        load_design(d)
    assert exc.value.path == "obstacles_from" and "JSON object" in exc.value.message


def test_cli_bad_layout_exits_2_and_writes_nothing(tmp_path):
    d = design_dict(file="missing.gds")
    src = save_design(tmp_path, d)
    out = tmp_path / "out"
    res = CliRunner().invoke(app, [str(src), "-o", str(out)])
    assert res.exit_code == 2, res.output
    assert "obstacles_from.file: layout file not found" in res.output
    assert "Traceback" not in res.output
    assert not out.exists()


# --------------------------------------------------------------------------- the example


def test_make_macro_is_byte_identical(tmp_path):
    outs = []
    for k in range(2):
        out = tmp_path / f"macro{k}.gds"
        subprocess.run([sys.executable, str(ROOT / "designs" / "make_macro.py"), "-o", str(out)],
                       check=True, capture_output=True)
        outs.append(out.read_bytes())
    assert outs[0] == outs[1] == (ROOT / "designs" / "macro.gds").read_bytes()


def test_macro_example_uses_the_layout():
    design = load_design(ROOT / "designs" / "macro.json")
    from_layout = [ob for ob in design.obstacles if ob.path.startswith("obstacles_from[")]
    assert {ob.layer for ob in from_layout} == {"M1", "M2", None}
    # 3 placed blocks x (L-shape on M1, chamfered block on M2, 3 contacts), the octagon
    assert sum(ob.layer == "M1" for ob in from_layout) == 3
    assert sum(ob.layer == "M2" for ob in from_layout) == 3
    assert sum(ob.layer is None for ob in from_layout) == 10
    assert any(len(ob.polygon.exterior.coords) == 9 for ob in from_layout)  # the octagon
    assert [p.rect for p in design.nets[0].pins] == [(3.0, 17.0, 5.0, 19.0), (95.0, 17.0, 97.0, 19.0)]
    assert [layer.directions for layer in design.layers] == ["all", "vertical", "horizontal"]


def test_raster_cache_changes_nothing():
    """`rasterise`'s per-shape cache (many copies of one cell) gives the uncached result."""
    design = load_design(ROOT / "designs" / "macro.json")
    a, b = rasterise(design), rasterise(design, cache=False)
    assert np.array_equal(a.blocked, b.blocked) and np.array_equal(a.forbidden, b.forbidden)


def test_layer_key_given_twice_in_the_file(tmp_path):
    write_layout(tmp_path / "lay.gds")
    text = json.dumps(design_dict()).replace('"2/0": "M2"', '"1/0": "M2"')
    src = tmp_path / "dup.json"
    src.write_text(text)
    with pytest.raises(DesignError) as exc:
        load_design(src)
    assert exc.value.path == "obstacles_from.layers.1/0" and "more than once" in exc.value.message


def test_repaired_polygons_keep_every_part():
    """make_valid may return collections of multipolygons and lines: every area part stays."""
    from shapely.validation import make_valid

    from era_route.layout import _polygons

    bowtie_with_spike = make_valid(Polygon([(0, 0), (2, 2), (2, 0), (0, 2), (0, 0), (1, -1)]))
    assert bowtie_with_spike.geom_type == "GeometryCollection"
    parts = [p for p in _polygons(bowtie_with_spike) if p.area > 0]
    assert sorted(round(p.area, 9) for p in parts) == [1.0, 1.0]
