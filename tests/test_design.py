"""Tests of era_route.design: the example designs, defaults, units and the error paths."""

from __future__ import annotations

import copy
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from shapely.geometry import Point, box

from era_route.design import load_design
from era_route.errors import DesignError
from era_route.model import Design, ViaDef

DESIGNS = Path(__file__).resolve().parent.parent / "designs"
DESIGN_FILES = sorted(DESIGNS.glob("*.json"))


def base() -> dict:
    """A small valid two-layer design; the bad-input cases each break one thing."""
    return {
        "name": "t",
        "die": [0, 0, 100, 80],
        "grid": {"pitch": 1.0},
        "rules": {"wire_width": 0.4, "spacing": 0.4},
        "layers": [{"name": "M1", "gds": [10, 0]}, {"name": "M2", "gds": [20, 0]}],
        "obstacles": [
            {"rect": [20, 20, 30, 40]},
            {"polygon": [[50, 50], [60, 50], [55, 60]], "layer": "M2"},
        ],
        "nets": [
            {"name": "a", "pins": [{"at": [2.5, 2.5]}, {"rect": [90, 70, 92, 72], "layer": "M2"}]},
            {"name": "b", "pins": [{"at": [10.5, 2.5]}, {"at": [10.5, 60.5]}, {"at": [70.5, 5.5]}]},
        ],
    }


# --------------------------------------------------------------------------- example designs


def _pin_shape(pin):
    return Point(pin.at) if pin.at is not None else box(*pin.rect)


def test_designs_present():
    names = {p.name for p in DESIGN_FILES}
    assert {"tiny.json", "board2.json", "dense.json", "macro.json"} <= names


@pytest.mark.parametrize("path", DESIGN_FILES, ids=lambda p: p.name)
def test_example_design_loads_and_is_sane(path):
    d = load_design(path)
    assert isinstance(d, Design)
    assert d.source == str(path)
    assert d.name == path.stem
    assert len(d.vias) == len(d.layers) - 1
    # the properties that make the examples routable: pins of different nets >= 2 pitches
    # apart, pins >= spacing + wire_width clear of obstacles on their layer
    clear = d.rules.spacing + d.rules.wire_width
    pins = [(net.name, pin, _pin_shape(pin)) for net in d.nets for pin in net.pins]
    for _, pin, shape in pins:
        for ob in d.obstacles:
            if ob.layer is None or ob.layer == pin.layer:
                assert shape.distance(ob.polygon) >= clear - 1e-9, (pin.path, ob.path)
    by_x = sorted(pins, key=lambda p: p[2].bounds[0])
    for i, (net_a, pin_a, sh_a) in enumerate(by_x):
        for net_b, pin_b, sh_b in by_x[i + 1 :]:
            if sh_b.bounds[0] - sh_a.bounds[2] > 2 * d.grid.pitch:
                break
            if net_a != net_b:
                assert sh_a.distance(sh_b) >= 2 * d.grid.pitch - 1e-9, (pin_a.path, pin_b.path)


def test_example_sizes():
    tiny = load_design(DESIGNS / "tiny.json")
    assert len(tiny.layers) == 1 and len(tiny.nets) == 4 and len(tiny.obstacles) == 2
    assert max(len(n.pins) for n in tiny.nets) == 3
    board = load_design(DESIGNS / "board2.json")
    assert [layer.name for layer in board.layers] == ["M1", "M2"]
    assert board.vias == (ViaDef("V1", (15, 0), 0.3, "M1", "M2"),)
    assert 25 <= len(board.nets) <= 35
    assert all(2 <= len(n.pins) <= 5 for n in board.nets)
    assert {o.layer for o in board.obstacles} == {None, "M1", "M2"}
    dense = load_design(DESIGNS / "dense.json")
    assert 300 <= len(dense.nets) <= 400
    assert all(2 <= len(n.pins) <= 4 for n in dense.nets)
    x0, y0, x1, y1 = dense.die
    assert round((x1 - x0) / dense.grid.pitch) == 400 and round((y1 - y0) / dense.grid.pitch) == 400


def test_make_dense_is_reproducible(tmp_path):
    out = tmp_path / "dense.json"
    subprocess.run(
        [sys.executable, str(DESIGNS / "make_dense.py"), "-o", str(out)],
        check=True,
        capture_output=True,
    )
    assert out.read_bytes() == (DESIGNS / "dense.json").read_bytes()


# --------------------------------------------------------------------------- defaults, units


def test_defaults():
    d = {
        "name": "t",
        "die": [10, 20, 50, 60],
        "grid": {"pitch": 2.0},
        "rules": {"wire_width": 0.5, "spacing": 0.3},
        "nets": [{"name": "a", "pins": [{"at": [12, 22]}, {"rect": [40, 40, 44, 44]}]}],
    }
    des = load_design(d)
    assert des.units == "um"
    assert des.grid.origin == (11.0, 21.0)
    assert des.rules.via_cost == 3.0
    assert [(layer.name, layer.gds) for layer in des.layers] == [("M1", (10, 0))]
    assert des.vias == ()
    assert des.obstacles == ()
    assert all(p.layer == "M1" for p in des.nets[0].pins)
    assert des.nets[0].path == "nets[0]"
    assert des.nets[0].pins[1].path == "nets[0].pins[1]"
    assert des.nets[0].pins[1].rect == (40.0, 40.0, 44.0, 44.0)
    assert des.nets[0].pins[1].centre == (42.0, 42.0)
    assert des.source is None


def test_default_vias_and_obstacle_layers():
    d = base()
    d["layers"].append({"name": "M3", "gds": [30, 2]})
    des = load_design(d)
    assert des.vias == (
        ViaDef("V1", (15, 0), 0.4, "M1", "M2"),
        ViaDef("V2", (25, 0), 0.4, "M2", "M3"),
    )
    assert des.obstacles[0].layer is None
    assert des.obstacles[1].layer == "M2"
    assert des.obstacles[0].path == "obstacles[0]"
    assert des.obstacles[0].polygon.equals(box(20, 20, 30, 40))
    assert math.isclose(des.obstacles[1].polygon.area, 50.0)
    assert des.nets[0].pins[1].layer == "M2"


def test_explicit_vias_and_origin():
    d = base()
    d["vias"] = [{"name": "VIA12", "gds": [15, 3], "size": 0.6}]
    d["grid"]["origin"] = [0, 0]
    d["rules"]["via_cost"] = 0
    des = load_design(d)
    assert des.vias == (ViaDef("VIA12", (15, 3), 0.6, "M1", "M2"),)
    assert des.grid.origin == (0.0, 0.0)
    assert des.rules.via_cost == 0.0
    d["vias"] = [{"name": "VIA12", "gds": [15, 3]}]  # size defaults to wire_width
    assert load_design(d).vias[0].size == 0.4


def test_nm_conversion():
    d = {
        "name": "nm_design",
        "units": "nm",
        "die": [0, 0, 100000, 80000],
        "grid": {"pitch": 500, "origin": [250, 250]},
        "rules": {"wire_width": 200, "spacing": 150, "via_cost": 2.5},
        "layers": [{"name": "M1", "gds": [10, 0]}, {"name": "M2", "gds": [20, 0]}],
        "vias": [{"name": "V1", "gds": [15, 0], "size": 300}],
        "obstacles": [{"rect": [20000, 20000, 30000, 40000]}, {"polygon": [[0, 0], [1000, 0], [0, 1000]]}],
        "nets": [{"name": "a", "pins": [{"at": [12500, 3500]}, {"rect": [90000, 70000, 92000, 72000]}]}],
    }
    des = load_design(d)
    assert des.units == "nm"
    assert des.die == (0.0, 0.0, 100.0, 80.0)
    assert des.grid.pitch == 0.5 and des.grid.origin == (0.25, 0.25)
    assert des.rules.wire_width == 0.2 and des.rules.spacing == 0.15
    assert des.rules.via_cost == 2.5  # unitless: not converted
    assert des.vias[0].size == 0.3
    assert des.obstacles[0].polygon.bounds == (20.0, 20.0, 30.0, 40.0)
    assert math.isclose(des.obstacles[1].polygon.area, 0.5)
    assert des.nets[0].pins[0].at == (12.5, 3.5)
    assert des.nets[0].pins[1].rect == (90.0, 70.0, 92.0, 72.0)
    # the default origin and the default via size are converted too
    del d["grid"]["origin"]
    del d["vias"][0]["size"]
    des = load_design(d)
    assert des.grid.origin == (0.25, 0.25)
    assert des.vias[0].size == 0.2


def test_file_and_dict_agree(tmp_path):
    p = tmp_path / "t.json"
    p.write_text(json.dumps(base()))
    from_file = load_design(p)
    assert from_file == load_design(base())  # `source` is not compared
    assert from_file.source == str(p)
    assert load_design(str(p)).source == str(p)


def test_input_not_modified():
    d = base()
    del d["layers"]  # exercise the defaulting paths too
    d["nets"][0]["pins"][1]["layer"] = "M1"
    d["obstacles"][1]["layer"] = "M1"
    snapshot = copy.deepcopy(d)
    load_design(d)
    assert d == snapshot
    d2 = base()
    snapshot2 = copy.deepcopy(d2)
    load_design(d2)
    assert d2 == snapshot2


def test_model_is_frozen():
    des = load_design(base())
    with pytest.raises(AttributeError):
        des.name = "x"  # type: ignore[misc]


# --------------------------------------------------------------------------- file errors


def test_missing_file(tmp_path):
    with pytest.raises(DesignError) as ei:
        load_design(tmp_path / "nope.json")
    assert ei.value.path == ""
    assert "not found" in ei.value.message and "nope.json" in ei.value.message


def test_not_json(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text('{\n  "name": "x",\n  "die": [0, 0, 1 1]\n}\n')
    with pytest.raises(DesignError) as ei:
        load_design(p)
    assert ei.value.path == ""
    assert "line 3 column" in ei.value.message and "not valid JSON" in ei.value.message


def test_top_level_not_object(tmp_path):
    p = tmp_path / "list.json"
    p.write_text("[1, 2]")
    with pytest.raises(DesignError) as ei:
        load_design(p)
    assert ei.value.path == ""


def test_duplicate_json_key(tmp_path):
    d = json.dumps(base())
    p = tmp_path / "dup.json"
    p.write_text(d.replace('"pitch": 1.0', '"pitch": 1.0, "pitch": 2.0'))
    with pytest.raises(DesignError) as ei:
        load_design(p)
    assert ei.value.path == "grid.pitch"


def test_nan_in_file(tmp_path):
    p = tmp_path / "nan.json"
    p.write_text(json.dumps(base()).replace('"spacing": 0.4', '"spacing": NaN'))
    with pytest.raises(DesignError) as ei:
        load_design(p)
    assert ei.value.path == "rules.spacing"


def test_wrong_source_type():
    with pytest.raises(DesignError):
        load_design(42)  # type: ignore[arg-type]


def test_error_str_has_path():
    d = base()
    d["rules"]["spacing"] = -1
    with pytest.raises(DesignError) as ei:
        load_design(d)
    assert str(ei.value).startswith("rules.spacing: ")


# --------------------------------------------------------------------------- bad inputs


def _set(path, value):
    """An edit that sets d[k0][k1]... = value (`_DELETE` deletes the key)."""

    def edit(d):
        target = d
        for key in path[:-1]:
            target = target[key]
        if value is _DELETE:
            del target[path[-1]]
        else:
            target[path[-1]] = value

    return edit


_DELETE = object()


BAD = [
    # (id, edit, expected path, fragment of the message)
    ("unknown-top-key", _set(("colour",), "red"), "colour", "allowed keys"),
    ("unknown-grid-key", _set(("grid", "pich"), 1), "grid.pich", "did you mean 'pitch'"),
    ("unknown-pin-key", _set(("nets", 1, "pins", 2, "lyr"), "M1"), "nets[1].pins[2].lyr", "allowed keys"),
    ("unknown-obstacle-key", _set(("obstacles", 0, "net"), "a"), "obstacles[0].net", "allowed keys"),
    ("unknown-layer-key", _set(("layers", 1, "dir"), "h"), "layers[1].dir", "allowed keys"),
    ("missing-name", _set(("name",), _DELETE), "name", "missing"),
    ("missing-nets", _set(("nets",), _DELETE), "nets", "missing"),
    ("missing-spacing", _set(("rules", "spacing"), _DELETE), "rules.spacing", "missing"),
    ("missing-wire-width", _set(("rules", "wire_width"), _DELETE), "rules.wire_width", "missing"),
    ("missing-pitch", _set(("grid",), {}), "grid.pitch", "missing"),
    ("bad-name-chars", _set(("name",), "my design"), "name", "file name"),
    ("bad-name-slash", _set(("name",), "../x"), "name", "file name"),
    ("empty-name", _set(("name",), ""), "name", "file name"),
    ("name-not-string", _set(("name",), 3), "name", "string"),
    ("description-not-string", _set(("description",), ["x"]), "description", "string"),
    ("bad-units", _set(("units",), "mm"), "units", '"nm"'),
    ("die-too-short", _set(("die",), [0, 0, 100]), "die", "4 numbers"),
    ("die-x1-le-x0", _set(("die",), [100, 0, 100, 80]), "die", "x1 must be > x0"),
    ("die-y1-le-y0", _set(("die",), [0, 80, 100, 0]), "die", "y1 must be > y0"),
    ("die-bool", _set(("die",), [0, False, 100, 80]), "die[1]", "boolean"),
    ("die-string", _set(("die",), [0, 0, "100", 80]), "die[2]", "string"),
    ("die-inf", _set(("die",), [0, 0, math.inf, 80]), "die[2]", "non-finite"),
    ("pitch-zero", _set(("grid", "pitch"), 0), "grid.pitch", "> 0"),
    ("pitch-negative", _set(("grid", "pitch"), -1), "grid.pitch", "> 0"),
    ("pitch-bool", _set(("grid", "pitch"), True), "grid.pitch", "boolean"),
    ("pitch-nan", _set(("grid", "pitch"), math.nan), "grid.pitch", "non-finite"),
    ("pitch-too-big", _set(("grid", "pitch"), 500), "grid.pitch", "too large"),
    ("origin-outside", _set(("grid", "origin"), [-1, 5]), "grid.origin", "outside the die"),
    ("origin-bad-shape", _set(("grid", "origin"), [1, 2, 3]), "grid.origin", "2 numbers"),
    ("origin-null-coord", _set(("grid", "origin"), [1, None]), "grid.origin[1]", "null"),
    ("grid-not-object", _set(("grid",), 1.0), "grid", "object"),
    ("wire-width-zero", _set(("rules", "wire_width"), 0), "rules.wire_width", "> 0"),
    ("spacing-negative", _set(("rules", "spacing"), -0.1), "rules.spacing", ">= 0"),
    ("via-cost-negative", _set(("rules", "via_cost"), -1), "rules.via_cost", ">= 0"),
    ("via-cost-string", _set(("rules", "via_cost"), "3"), "rules.via_cost", "string"),
    ("layers-empty", _set(("layers",), []), "layers", "at least one layer"),
    ("layers-not-list", _set(("layers",), {"name": "M1"}), "layers", "array"),
    ("layer-dup-name", _set(("layers", 1, "name"), "M1"), "layers[1].name", "duplicate"),
    ("layer-name-space", _set(("layers", 1, "name"), "M 2"), "layers[1].name", "whitespace"),
    ("layer-name-empty", _set(("layers", 0, "name"), ""), "layers[0].name", "non-empty"),
    ("layer-gds-range", _set(("layers", 1, "gds"), [70000, 0]), "layers[1].gds", "out of range"),
    ("layer-gds-negative", _set(("layers", 1, "gds"), [20, -1]), "layers[1].gds", "out of range"),
    ("layer-gds-float", _set(("layers", 1, "gds"), [20.0, 0]), "layers[1].gds", "integers"),
    ("layer-gds-three", _set(("layers", 1, "gds"), [20, 0, 0]), "layers[1].gds", "pair"),
    ("layer-gds-bool", _set(("layers", 1, "gds"), [20, True]), "layers[1].gds", "boolean"),
    ("layer-gds-dup", _set(("layers", 1, "gds"), [10, 0]), "layers[1].gds", "already used"),
    ("layer-missing-gds", _set(("layers", 1, "gds"), _DELETE), "layers[1].gds", "missing"),
    ("vias-count", _set(("vias",), []), "vias", "expected 1 via"),
    ("vias-count-many", _set(("vias",), [{"name": "V1", "gds": [15, 0]}] * 2), "vias", "got 2"),
    ("via-size-zero", _set(("vias",), [{"name": "V1", "gds": [15, 0], "size": 0}]), "vias[0].size", "> 0"),
    ("via-gds-bad", _set(("vias",), [{"name": "V1", "gds": [15]}]), "vias[0].gds", "pair"),
    ("via-gds-clash", _set(("vias",), [{"name": "V1", "gds": [20, 0]}]), "vias[0].gds", "already used"),
    ("via-name-is-layer", _set(("vias",), [{"name": "M2", "gds": [15, 0]}]), "vias[0].name", "layer name"),
    ("via-unknown-key", _set(("vias",), [{"name": "V1", "gds": [15, 0], "cuts": 1}]), "vias[0].cuts", "allowed"),
    (
        "default-via-gds-clash",
        _set(("layers",), [{"name": "M1", "gds": [10, 0]}, {"name": "M2", "gds": [15, 0]}]),
        "vias",
        "give 'vias' explicitly",
    ),
    ("obstacles-not-list", _set(("obstacles",), {"rect": [0, 0, 1, 1]}), "obstacles", "array"),
    ("obstacle-neither", _set(("obstacles", 0), {"layer": "M1"}), "obstacles[0]", "exactly one"),
    (
        "obstacle-both",
        _set(("obstacles", 0), {"rect": [0, 0, 1, 1], "polygon": [[0, 0], [1, 0], [0, 1]]}),
        "obstacles[0]",
        "exactly one",
    ),
    ("obstacle-rect-x", _set(("obstacles", 0, "rect"), [30, 20, 20, 40]), "obstacles[0].rect", "x0 must be < x1"),
    ("obstacle-rect-y", _set(("obstacles", 0, "rect"), [20, 40, 30, 40]), "obstacles[0].rect", "y0 must be < y1"),
    ("obstacle-rect-nan", _set(("obstacles", 0, "rect"), [20, 20, math.nan, 40]), "obstacles[0].rect[2]", "finite"),
    ("obstacle-layer-unknown", _set(("obstacles", 1, "layer"), "M7"), "obstacles[1].layer", "unknown layer"),
    ("obstacle-layer-type", _set(("obstacles", 1, "layer"), 2), "obstacles[1].layer", "string"),
    ("polygon-two-points", _set(("obstacles", 1, "polygon"), [[0, 0], [1, 1]]), "obstacles[1].polygon", "at least 3"),
    (
        "polygon-closed-two-points",
        _set(("obstacles", 1, "polygon"), [[0, 0], [1, 1], [0, 0]]),
        "obstacles[1].polygon",
        "at least 3",
    ),
    (
        "polygon-bowtie",
        _set(("obstacles", 1, "polygon"), [[0, 0], [10, 10], [10, 0], [0, 10]]),
        "obstacles[1].polygon",
        "Self-intersection",
    ),
    (
        "polygon-collinear",
        _set(("obstacles", 1, "polygon"), [[0, 0], [5, 0], [10, 0]]),
        "obstacles[1].polygon",
        "invalid polygon",
    ),
    ("polygon-bad-point", _set(("obstacles", 1, "polygon"), [[0, 0], [5], [10, 0]]), "obstacles[1].polygon[1]", "2 numbers"),
    ("polygon-bad-coord", _set(("obstacles", 1, "polygon"), [[0, 0], [5, "a"], [10, 0]]), "obstacles[1].polygon[1][1]", "string"),
    ("nets-not-list", _set(("nets",), {"a": 1}), "nets", "array"),
    ("net-not-object", _set(("nets", 1), "b"), "nets[1]", "object"),
    ("net-dup-name", _set(("nets", 1, "name"), "a"), "nets[1].name", "duplicate net name 'a'"),
    ("net-name-tab", _set(("nets", 1, "name"), "b\tc"), "nets[1].name", "whitespace"),
    ("net-name-not-string", _set(("nets", 1, "name"), 7), "nets[1].name", "string"),
    ("net-one-pin", _set(("nets", 0, "pins"), [{"at": [2.5, 2.5]}]), "nets[0].pins", "at least 2 pins"),
    ("net-no-pins", _set(("nets", 0, "pins"), []), "nets[0].pins", "at least 2 pins"),
    ("net-missing-pins", _set(("nets", 0, "pins"), _DELETE), "nets[0].pins", "missing"),
    ("pin-neither", _set(("nets", 1, "pins", 1), {"layer": "M1"}), "nets[1].pins[1]", "exactly one"),
    ("pin-both", _set(("nets", 1, "pins", 1), {"at": [1, 1], "rect": [0, 0, 2, 2]}), "nets[1].pins[1]", "exactly one"),
    ("pin-outside-die", _set(("nets", 1, "pins", 1, "at"), [10.5, 80.5]), "nets[1].pins[1].at", "outside the die"),
    ("pin-rect-outside", _set(("nets", 0, "pins", 1, "rect"), [99, 70, 101, 72]), "nets[0].pins[1].rect", "not inside the die"),
    ("pin-rect-inverted", _set(("nets", 0, "pins", 1, "rect"), [92, 70, 90, 72]), "nets[0].pins[1].rect", "x0 must be < x1"),
    ("pin-rect-flat", _set(("nets", 0, "pins", 1, "rect"), [90, 70, 92, 70]), "nets[0].pins[1].rect", "y0 must be < y1"),
    ("pin-at-bool", _set(("nets", 1, "pins", 0, "at"), [True, 2.5]), "nets[1].pins[0].at[0]", "boolean"),
    ("pin-at-string", _set(("nets", 1, "pins", 0, "at"), "10,2"), "nets[1].pins[0].at", "array"),
    ("pin-layer-unknown", _set(("nets", 1, "pins", 2, "layer"), "M3"), "nets[1].pins[2].layer", "unknown layer"),
    ("pin-layer-null", _set(("nets", 1, "pins", 2, "layer"), None), "nets[1].pins[2].layer", "null"),
    ("pin-same-point", _set(("nets", 1, "pins", 2, "at"), [2.5, 2.5]), "nets[1].pins[2]", "nets[0].pins[0]"),
    (
        "pin-point-in-rect",
        _set(("nets", 1, "pins", 2), {"at": [91, 71], "layer": "M2"}),
        "nets[1].pins[2]",
        "nets[0].pins[1]",
    ),
    (
        "pin-rects-overlap",
        _set(("nets", 1, "pins", 0), {"rect": [91, 71, 95, 75], "layer": "M2"}),
        "nets[1].pins[0]",
        "nets[0].pins[1]",
    ),
    ("pitch-below-width-plus-spacing", _set(("grid", "pitch"), 0.75), "rules", "wire_width + spacing = 0.8"),
    ("grid-fine-not-bool", _set(("grid", "fine"), "yes"), "grid.fine", "true or false"),
    ("pin-in-obstacle", _set(("nets", 1, "pins", 1, "at"), [25.5, 30.5]), "nets[1].pins[1]", "obstacles[0]"),
    ("pin-disc-overlaps-obstacle", _set(("nets", 1, "pins", 1, "at"), [19.9, 30.5]), "nets[1].pins[1]",
     "covered by obstacles[0] (on every layer)"),
    ("pad-overlaps-obstacle", _set(("nets", 0, "pins", 1), {"rect": [29, 39, 31, 41]}), "nets[0].pins[1]",
     "obstacles[0]"),
    ("pin-in-layer-obstacle", _set(("nets", 0, "pins", 1), {"at": [55, 52], "layer": "M2"}), "nets[0].pins[1]",
     "obstacles[1] (on M2)"),
]


@pytest.mark.parametrize("edit,path,fragment", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_input(edit, path, fragment):
    d = base()
    edit(d)
    snapshot = copy.deepcopy(d)
    with pytest.raises(DesignError) as ei:
        load_design(d)
    assert ei.value.path == path, ei.value
    assert fragment in ei.value.message, ei.value
    assert "\n" not in str(ei.value)
    assert str(ei.value) == f"{path}: {ei.value.message}"
    assert d == snapshot  # not modified (a NaN compares equal to itself by identity here)


def test_fine_grid_is_allowed_when_asked():
    d = base()
    d["grid"] = {"pitch": 0.5, "fine": True}
    assert load_design(d).grid.pitch == 0.5


def test_pins_beside_or_under_other_layer_obstacles_are_allowed():
    d = base()
    d["nets"][1]["pins"][1]["at"] = [19.8, 30.5]  # the disc (r = 0.2) just touches obstacles[0]
    d["nets"][0]["pins"][0] = {"at": [55, 52], "layer": "M1"}  # obstacles[1] is on M2 only
    load_design(d)


def test_empty_file(tmp_path):
    p = tmp_path / "empty.json"
    p.write_text("")
    with pytest.raises(DesignError) as ei:
        load_design(p)
    assert "not valid JSON" in str(ei.value) or "empty" in str(ei.value), ei.value


def test_same_location_on_other_layer_is_allowed():
    d = base()
    d["nets"][1]["pins"][2] = {"at": [2.5, 2.5], "layer": "M2"}  # net a's pin 0 is on M1
    load_design(d)


def test_same_net_pins_may_overlap():
    d = base()
    d["nets"][1]["pins"][2] = {"at": [10.5, 2.5]}
    load_design(d)


def test_obstacle_layer_null_means_every_layer():
    d = base()
    d["obstacles"][1]["layer"] = None
    assert load_design(d).obstacles[1].layer is None


def test_polygon_closed_ring_accepted():
    d = base()
    d["obstacles"][1]["polygon"] = [[50, 50], [60, 50], [55, 60], [50, 50]]
    assert len(load_design(d).obstacles[1].polygon.exterior.coords) == 4


def test_one_layer_with_empty_vias():
    d = base()
    d["layers"] = d["layers"][:1]
    d["nets"][0]["pins"][1]["layer"] = "M1"
    del d["obstacles"][1]
    d["vias"] = []
    assert load_design(d).vias == ()
    d["vias"] = [{"name": "V1", "gds": [15, 0]}]
    with pytest.raises(DesignError) as ei:
        load_design(d)
    assert ei.value.path == "vias"


def test_grid_too_large_to_index():
    d = base()
    d["die"] = [0, 0, 1e6, 1e6]
    d["grid"] = {"pitch": 0.01, "fine": True}
    with pytest.raises(DesignError) as ei:
        load_design(d)
    assert ei.value.path == "grid.pitch"
    assert "coarser pitch" in str(ei.value)


@pytest.mark.parametrize("edit, path, words", [
    # a layer's pins and obstacles go on datatypes D+1 and D+2: they may not collide
    (lambda d: d["layers"][1].update(gds=[10, 1]), "layers[1].gds", "already used"),
    (lambda d: d["layers"][1].update(gds=[10, 2]), "layers[1].gds", "already used"),
    (lambda d: d.update(vias=[{"name": "V1", "gds": [10, 2]}]), "vias[0].gds", "already used"),
    (lambda d: d["layers"][0].update(gds=[10, 65534]), "layers[0].gds", "too large"),
    # GDS/DEF hold nanometres in 32-bit integers
    (lambda d: d.update(die=[0, 0, 1e7, 1e7], grid={"pitch": 1e5}), "die[2]", "can hold"),
    (lambda d: d["obstacles"].append({"rect": [0, 0, 5e6, 10]}), "obstacles[2]", "can hold"),
    (lambda d: d["rules"].update(via_cost=1e12), "rules.via_cost", "above the limit"),
    # no overflow on the way to the node-count check
    (lambda d: d.update(die=[0, 0, 1e5, 1e5], grid={"pitch": 1e-300, "fine": True}), "grid.pitch",
     "coarser pitch"),
])
def test_limits(edit, path, words):
    d = base()
    edit(d)
    with pytest.raises(DesignError) as ei:
        load_design(d)
    assert ei.value.path == path
    assert words in str(ei.value)
