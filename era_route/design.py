"""Load and validate design files (JSON format v1) into the frozen `model.Design`.

`load_design` accepts a file path or an already-parsed dict. Validation is strict: any
problem raises `DesignError(path, message)`, where `path` is the JSON path of the offending
field (``nets[3].pins[1].rect``, ``rules.spacing``, ``layers[1].gds``; ``""`` for the file
itself) and `message` says in one line what is wrong and what is expected. The format is
documented in ``docs/design-format.md``.

Obstacles (and label pins) may also come from a GDS/OASIS layout (``obstacles_from``), read
by `era_route.layout`; a layer's ``directions`` limits its planar moves (rasterised in
`era_route.raster`).

Validation runs on the numbers as written (so messages quote the user's own values and
units); lengths are converted to micrometres only when the model is built. The input dict is
only read, never modified.
"""

from __future__ import annotations

import difflib
import json
import math
import numbers
import os
import re
from collections.abc import Mapping, Sequence
from typing import Any

import shapely
from shapely.geometry import Point, Polygon, box
from shapely.validation import explain_validity

from .errors import DesignError
from .layout import LayoutFile
from .tech import check_vias
from .model import (LAYER_DIRECTIONS, PREFERRED_DIRECTIONS, Design, EndOfLine, GridSpec, Layer, Net, Obstacle, Pin,
                    Rules, SpacingTable, ViaDef, ViaShape)

MAX_WRONG_WAY_COST = 1000  # the weighted search's largest move multiplier

__all__ = ["load_design", "FORMAT_VERSION", "DEFAULT_VIA_COST", "DEFAULT_LAYERS"]

FORMAT_VERSION = 1
DEFAULT_VIA_COST = 3.0
MAX_NODES = 2_000_000_000  # grid nodes over all layers: the kernels index nodes with int32
# (the memory limit, which is usually lower, is checked when routing: era_route.resources)
MAX_COORD_UM = 1_000_000.0  # |coordinate| limit: GDS/DEF hold nanometres in 32-bit integers
MAX_VIA_COST = 1000.0  # the search's bucket queue spans the largest step cost
LAYER_DATATYPES = 3  # a layer's gds (L, D) also uses (L, D+1) for pins, (L, D+2) for obstacles
DEFAULT_LAYERS: tuple[dict[str, Any], ...] = ({"name": "M1", "gds": [10, 0]},)
UNITS = {"um": 1.0, "nm": 1.0 / 1000.0}

_DESIGN_NAME_RE = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")
_DESIGN_NAME_MAX = 128
_BAD_NAME_CHARS = re.compile(r'[\s;"\x00-\x1f\x7f]')

_TOP_REQUIRED = ("name", "die", "grid", "rules", "nets")
_TOP_OPTIONAL = ("description", "units", "layers", "vias", "obstacles", "obstacles_from")


# --------------------------------------------------------------------------- JSON reading


class _JsonObject(dict):
    """A parsed JSON object that remembers keys given more than once."""

    duplicates: tuple[str, ...] = ()


def _object_pairs(pairs: list[tuple[str, Any]]) -> _JsonObject:
    obj = _JsonObject()
    dups: list[str] = []
    for key, value in pairs:
        if key in obj and key not in dups:
            dups.append(key)
        obj[key] = value
    obj.duplicates = tuple(dups)
    return obj


def _read_json(path: str) -> Any:
    try:
        with open(path, encoding="utf-8-sig") as fh:
            text = fh.read()
    except FileNotFoundError:
        raise DesignError("", f"design file not found: {path!r}") from None
    except IsADirectoryError:
        raise DesignError("", f"{path!r} is a directory, expected a JSON design file") from None
    except UnicodeDecodeError as exc:
        raise DesignError(
            "", f"{path!r} is not UTF-8 text (byte {exc.start}); expected a JSON design file"
        ) from None
    except OSError as exc:
        raise DesignError("", f"cannot read design file {path!r}: {exc.strerror or exc}") from None
    try:
        return json.loads(text, object_pairs_hook=_object_pairs)
    except json.JSONDecodeError as exc:
        raise DesignError(
            "",
            f"{path!r} is not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}",
        ) from None
    except RecursionError:
        raise DesignError("", f"{path!r} is nested too deeply to be a design file") from None


# --------------------------------------------------------------------------- small checkers


def _key_path(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _describe(value: Any) -> str:
    """How a value looks in JSON terms, for error messages."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean (" + ("true" if value else "false") + ")"
    if isinstance(value, numbers.Number):
        return f"the number {value!r}"
    if isinstance(value, str):
        shown = value if len(value) <= 40 else value[:37] + "..."
        return f"the string {shown!r}"
    if isinstance(value, Mapping):
        return "an object"
    if isinstance(value, (list, tuple)):
        return f"an array of {len(value)}"
    return f"a Python {type(value).__name__}"


def _fmt(v: float) -> str:
    return f"{v:g}"


def _obj(
    value: Any, path: str, required: Sequence[str], optional: Sequence[str], what: str
) -> Mapping[str, Any]:
    """Check `value` is an object with exactly the allowed keys, all required ones present."""
    if not isinstance(value, Mapping):
        raise DesignError(path, f"expected {what} (a JSON object), got {_describe(value)}")
    allowed = tuple(required) + tuple(optional)
    allowed_text = ", ".join(sorted(allowed))
    for key in value:
        if not isinstance(key, str):
            raise DesignError(path, f"object keys must be strings, got {_describe(key)}")
        if key not in allowed:
            close = difflib.get_close_matches(key, allowed, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise DesignError(
                _key_path(path, key), f"unknown key {key!r}{hint}; allowed keys: {allowed_text}"
            )
    for key in getattr(value, "duplicates", ()):
        raise DesignError(_key_path(path, key), f"key {key!r} is given more than once")
    for key in required:
        if key not in value:
            raise DesignError(_key_path(path, key), f"required field {key!r} is missing")
    return value


def _array(value: Any, path: str, what: str) -> Sequence[Any]:
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
        raise DesignError(path, f"expected {what} (a JSON array), got {_describe(value)}")
    return value


def _num(value: Any, path: str, what: str = "a number") -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise DesignError(path, f"expected {what}, got {_describe(value)}")
    try:
        f = float(value)
    except (OverflowError, ValueError):
        f = math.inf
    if not math.isfinite(f):
        raise DesignError(path, f"expected {what}, got the non-finite value {value!r}")
    return f


def _positive(value: Any, path: str, what: str) -> float:
    f = _num(value, path, f"{what} (a number > 0)")
    if f <= 0:
        raise DesignError(path, f"{what} must be > 0, got {_fmt(f)}")
    return f


def _non_negative(value: Any, path: str, what: str) -> float:
    f = _num(value, path, f"{what} (a number >= 0)")
    if f < 0:
        raise DesignError(path, f"{what} must be >= 0, got {_fmt(f)}")
    return f


def _string(value: Any, path: str, what: str) -> str:
    if not isinstance(value, str):
        raise DesignError(path, f"expected {what} (a string), got {_describe(value)}")
    return value


def _name(value: Any, path: str, what: str) -> str:
    """A net/layer/via name: it goes into DEF/LEF, so no whitespace, quotes or semicolons."""
    s = _string(value, path, what)
    if not s:
        raise DesignError(path, f"{what} must be a non-empty string")
    bad = _BAD_NAME_CHARS.search(s)
    if bad:
        raise DesignError(
            path,
            f"{what} {s!r} contains {bad.group()!r}; names may not contain whitespace, "
            "control characters, '\"' or ';'",
        )
    return s


def _design_name(value: Any, path: str) -> str:
    s = _string(value, path, "the design name")
    if not _DESIGN_NAME_RE.fullmatch(s) or len(s) > _DESIGN_NAME_MAX:
        raise DesignError(
            path,
            f"design name {s!r} is not usable as a file name; expected 1-{_DESIGN_NAME_MAX} "
            "characters of A-Z a-z 0-9 _ . - not starting with '.' or '-'",
        )
    return s


def _point(value: Any, path: str) -> tuple[float, float]:
    arr = _array(value, path, "a point [x, y]")
    if len(arr) != 2:
        raise DesignError(path, f"expected a point [x, y] of 2 numbers, got {len(arr)} value(s)")
    return (_num(arr[0], f"{path}[0]", "a number (x)"), _num(arr[1], f"{path}[1]", "a number (y)"))


def _rect(value: Any, path: str, what: str = "a rectangle") -> tuple[float, float, float, float]:
    arr = _array(value, path, f"{what} [x0, y0, x1, y1]")
    if len(arr) != 4:
        raise DesignError(
            path, f"expected {what} [x0, y0, x1, y1] of 4 numbers, got {len(arr)} value(s)"
        )
    names = ("x0", "y0", "x1", "y1")
    x0, y0, x1, y1 = (_num(v, f"{path}[{i}]", f"a number ({names[i]})") for i, v in enumerate(arr))
    if x0 >= x1:
        raise DesignError(path, f"x0 must be < x1 in [x0, y0, x1, y1], got x0={_fmt(x0)} x1={_fmt(x1)}")
    if y0 >= y1:
        raise DesignError(path, f"y0 must be < y1 in [x0, y0, x1, y1], got y0={_fmt(y0)} y1={_fmt(y1)}")
    return (x0, y0, x1, y1)


def _gds(value: Any, path: str) -> tuple[int, int]:
    expected = "a GDS [layer, datatype] pair of two integers in 0..65535"
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)) or len(value) != 2:
        raise DesignError(path, f"expected {expected}, got {_describe(value)}")
    out = []
    for i, v in enumerate(value):
        part = ("layer", "datatype")[i]
        if isinstance(v, bool) or not isinstance(v, numbers.Integral):
            raise DesignError(path, f"expected {expected}; the {part} is {_describe(v)}")
        if not 0 <= int(v) <= 65535:
            raise DesignError(path, f"expected {expected}; the {part} {int(v)} is out of range")
        out.append(int(v))
    return (out[0], out[1])


def _inside(x0: float, y0: float, x1: float, y1: float, die: tuple[float, ...]) -> bool:
    return die[0] <= x0 and die[1] <= y0 and x1 <= die[2] and y1 <= die[3]


def _die_text(die: tuple[float, ...]) -> str:
    return "[" + ", ".join(_fmt(v) for v in die) + "]"


# --------------------------------------------------------------------------- the loader


def load_design(source: str | os.PathLike | Mapping[str, Any]) -> Design:
    """Read a design (a JSON file path, or a dict in the same shape) and validate it.

    Returns the frozen `Design`, with every length in micrometres. Raises `DesignError`
    naming the JSON path of the first problem found.
    """
    if isinstance(source, Mapping):
        return _build(source, None)
    if isinstance(source, (str, os.PathLike)):
        path = os.fspath(source)
        if isinstance(path, bytes):
            path = os.fsdecode(path)
        return _build(_read_json(path), path)
    raise DesignError(
        "", f"load_design expects a file path or a dict, got a {type(source).__name__}"
    )


def _build(data: Any, source: str | None) -> Design:
    if not isinstance(data, Mapping):
        raise DesignError("", f"a design must be a JSON object at the top level, got {_describe(data)}")
    _obj(data, "", _TOP_REQUIRED, _TOP_OPTIONAL, "a design")

    if "description" in data:
        _string(data["description"], "description", "a free-text description")

    units = data.get("units", "um")
    if not isinstance(units, str) or units not in UNITS:
        raise DesignError("units", f"expected \"um\" or \"nm\", got {_describe(units)}")
    scale = UNITS[units]

    def s(v: float) -> float:
        return v * 1.0 if scale == 1.0 else v / 1000.0

    name = _design_name(data["name"], "name")

    # die ------------------------------------------------------------------
    die = _die(data["die"])
    for i, v in enumerate(die):
        if abs(s(v)) > MAX_COORD_UM:
            raise DesignError(f"die[{i}]", f"{_fmt(v)} {units} is beyond the +-{MAX_COORD_UM:g} um that "
                              "GDS and DEF coordinates (nanometres, 32-bit) can hold")

    # grid -----------------------------------------------------------------
    grid = _obj(data["grid"], "grid", ("pitch",), ("origin", "fine"), "the grid")
    pitch = _positive(grid["pitch"], "grid.pitch", "the grid pitch")
    if "origin" in grid:
        ox, oy = _point(grid["origin"], "grid.origin")
        if not _inside(ox, oy, ox, oy, die):
            raise DesignError(
                "grid.origin",
                f"origin ({_fmt(ox)}, {_fmt(oy)}) is outside the die {_die_text(die)}; "
                "expected a point inside it",
            )
        origin = (s(ox), s(oy))
        origin_raw = (ox, oy)
    else:
        ox, oy = die[0] + pitch / 2.0, die[1] + pitch / 2.0
        if not _inside(ox, oy, ox, oy, die):
            raise DesignError(
                "grid.pitch",
                f"pitch {_fmt(pitch)} is too large for the die {_die_text(die)}: not even one "
                "node fits (the default origin is the die lower-left corner + pitch/2)",
            )
        origin = (s(die[0]) + s(pitch) / 2.0, s(die[1]) + s(pitch) / 2.0)
        origin_raw = (ox, oy)

    # rules ----------------------------------------------------------------
    r = _obj(data["rules"], "rules", ("wire_width", "spacing"), ("via_cost",), "the rules")
    wire_width = _positive(r["wire_width"], "rules.wire_width", "wire_width")
    spacing = _non_negative(r["spacing"], "rules.spacing", "spacing")
    via_cost = DEFAULT_VIA_COST
    if "via_cost" in r:
        via_cost = _non_negative(r["via_cost"], "rules.via_cost", "via_cost")
        if via_cost > MAX_VIA_COST:
            raise DesignError("rules.via_cost", f"via_cost {_fmt(via_cost)} is above the limit "
                              f"{MAX_VIA_COST:g} (it is in units of one pitch step)")
    fine = grid.get("fine", False)
    if not isinstance(fine, bool):
        raise DesignError("grid.fine", f"expected true or false, got {json.dumps(fine)}")
    rules = Rules(wire_width=s(wire_width), spacing=s(spacing), via_cost=via_cost)

    # layers ---------------------------------------------------------------
    gds_used: dict[tuple[int, int], str] = {}
    layers = _layers(data.get("layers", DEFAULT_LAYERS), "layers" in data, gds_used, s)
    raw_rules = {ly.name: (wire_width if ly.width is None else ly.width / s(1.0),
                           spacing if ly.spacing is None else ly.spacing / s(1.0)) for ly in layers}
    for i, ly in enumerate(layers):
        w_l, s_l = raw_rules[ly.name]
        if w_l + s_l > pitch * (1.0 + 1e-9) and not fine:
            own = ly.width is not None or ly.spacing is not None
            where, what = (f"layers[{i}]", f"layer {ly.name}'s width + spacing") if own else \
                ("rules", "wire_width + spacing")
            raise DesignError(
                where, f"{what} = {_fmt(w_l + s_l)} is more than grid.pitch "
                f"{_fmt(pitch)}: wires on neighbouring grid tracks would violate the spacing; use a "
                "pitch of at least width + spacing, or set \"grid\": {\"fine\": true} to route on "
                "the finer grid anyway (the router then keeps wires more than one track apart)")
    layer_names = {layer.name for layer in layers}
    names_text = ", ".join(layer.name for layer in layers)

    # the grid, with the one-node border the kernels pad it with, must fit their int32 indices
    nodes = len(layers) * ((die[2] - origin_raw[0]) / pitch + 3.0) * ((die[3] - origin_raw[1]) / pitch + 3.0)
    if not math.isfinite(nodes) or nodes > MAX_NODES:
        raise DesignError(
            "grid.pitch",
            f"pitch {_fmt(pitch)} gives {nodes:.3g} grid nodes over {len(layers)} layer(s), more than "
            f"the {MAX_NODES:.3g} era-route can index; use a coarser pitch",
        )

    # vias -----------------------------------------------------------------
    vias = _vias(data, layers, wire_width, s, gds_used, raw_rules)
    half_width = {name: w / 2.0 for name, (w, _) in raw_rules.items()}

    # obstacles ------------------------------------------------------------
    obstacles: list[Obstacle] = []
    raw_obs = _array(data.get("obstacles", []), "obstacles", "a list of obstacles")
    for i, item in enumerate(raw_obs):
        obstacles.append(_obstacle(item, f"obstacles[{i}]", layer_names, names_text, s))
    from_layout = None
    if "obstacles_from" in data:
        from_layout = _LayoutObstacles(data["obstacles_from"], source, layer_names, names_text, s)

    # nets -----------------------------------------------------------------
    raw_nets = _array(data["nets"], "nets", "a list of nets")
    nets: list[Net] = []
    seen_nets: dict[str, str] = {}
    raw_pin_boxes: list[tuple[str, tuple[float, float, float, float], int, str]] = []
    net_of_pin: dict[str, str] = {}
    for i, item in enumerate(raw_nets):
        npath = f"nets[{i}]"
        n = _obj(item, npath, ("name", "pins"), (), "a net")
        net_name = _name(n["name"], f"{npath}.name", "the net name")
        if net_name in seen_nets:
            raise DesignError(
                f"{npath}.name", f"duplicate net name {net_name!r} (also {seen_nets[net_name]})"
            )
        seen_nets[net_name] = npath
        raw_pins = _array(n["pins"], f"{npath}.pins", "a list of pins")
        if len(raw_pins) < 2:
            raise DesignError(
                f"{npath}.pins",
                f"net {net_name!r} has {len(raw_pins)} pin(s); a net needs at least 2 pins",
            )
        pins = []
        for j, p in enumerate(raw_pins):
            ppath = f"{npath}.pins[{j}]"
            pin, raw_box = _pin(p, ppath, die, layers[0].name, layer_names, names_text, s, half_width,
                                from_layout)
            pins.append(pin)
            raw_pin_boxes.append((pin.layer, raw_box, i, ppath))
            net_of_pin[ppath] = net_name
        nets.append(Net(name=net_name, pins=tuple(pins), path=npath))

    _check_pin_collisions(raw_pin_boxes, net_of_pin)
    if from_layout is not None:  # after the nets: label pins' shapes are pins, not obstacles
        obstacles.extend(from_layout.obstacles())
    _check_pins_clear_of_obstacles(nets, obstacles, {n: s(h) for n, h in half_width.items()})
    check_vias(layers, vias)

    return Design(
        name=name,
        units=units,
        die=tuple(s(v) for v in die),  # type: ignore[arg-type]
        grid=GridSpec(pitch=s(pitch), origin=origin),
        rules=rules,
        layers=layers,
        vias=vias,
        obstacles=tuple(obstacles),
        nets=tuple(nets),
        source=source,
    )


def _die(value: Any) -> tuple[float, float, float, float]:
    arr = _array(value, "die", "the die [x0, y0, x1, y1]")
    if len(arr) != 4:
        raise DesignError("die", f"expected the die [x0, y0, x1, y1] of 4 numbers, got {len(arr)} value(s)")
    names = ("x0", "y0", "x1", "y1")
    x0, y0, x1, y1 = (_num(v, f"die[{i}]", f"a number ({names[i]})") for i, v in enumerate(arr))
    if x1 <= x0:
        raise DesignError("die", f"die x1 must be > x0, got x0={_fmt(x0)} x1={_fmt(x1)}")
    if y1 <= y0:
        raise DesignError("die", f"die y1 must be > y0, got y0={_fmt(y0)} y1={_fmt(y1)}")
    return (x0, y0, x1, y1)


def _layers(value: Any, given: bool, gds_used: dict[tuple[int, int], str], s: Any) -> tuple[Layer, ...]:
    arr = _array(value, "layers", "a list of layers")
    if not arr:
        raise DesignError("layers", "at least one layer is needed (omit 'layers' for one layer M1 at GDS 10/0)")
    out: list[Layer] = []
    seen: dict[str, str] = {}
    for i, item in enumerate(arr):
        path = f"layers[{i}]"
        d = _obj(item, path, ("name", "gds"),
                 ("directions", "width", "spacing", "direction", "spacing_table", "min_area",
                  "end_of_line", "wrong_way_cost"), "a layer")
        lname = _name(d["name"], f"{path}.name", "the layer name")
        if lname in seen:
            raise DesignError(f"{path}.name", f"duplicate layer name {lname!r} (also {seen[lname]})")
        seen[lname] = path
        gds = _gds(d["gds"], f"{path}.gds")
        if gds[1] > 65535 - (LAYER_DATATYPES - 1):
            raise DesignError(f"{path}.gds", f"datatype {gds[1]} is too large: a layer also uses datatypes "
                              f"D+1 (pins) and D+2 (obstacles), so D must be at most {65535 - LAYER_DATATYPES + 1}")
        own = [(gds[0], gds[1] + k) for k in range(LAYER_DATATYPES)]
        for pair in own:
            if pair in gds_used:
                raise DesignError(
                    f"{path}.gds", f"GDS {pair[0]}/{pair[1]} is already used by {gds_used[pair]}; a layer "
                    f"at {gds[0]}/{gds[1]} takes datatypes {gds[1]}..{gds[1] + LAYER_DATATYPES - 1} "
                    "(wires, pins, obstacles)")
        for pair in own:
            gds_used[pair] = path
        directions = d.get("directions", "all")
        if not isinstance(directions, str) or directions not in LAYER_DIRECTIONS:
            allowed = ", ".join(f'"{v}"' for v in LAYER_DIRECTIONS)
            raise DesignError(f"{path}.directions", f"expected one of {allowed}, got {_describe(directions)}")
        width = s(_positive(d["width"], f"{path}.width", "the wire width")) if "width" in d else None
        spacing = s(_non_negative(d["spacing"], f"{path}.spacing", "the spacing")) if "spacing" in d else None
        direction = d.get("direction")
        if direction is not None and direction not in PREFERRED_DIRECTIONS:
            raise DesignError(f"{path}.direction", "expected \"horizontal\" or \"vertical\" (the preferred "
                              f"direction), got {_describe(direction)}")
        table = _spacing_table(d["spacing_table"], f"{path}.spacing_table", s) if "spacing_table" in d else None
        min_area = (s(s(_positive(d["min_area"], f"{path}.min_area", "the minimum area")))
                    if "min_area" in d else None)
        eol = _end_of_line(d["end_of_line"], f"{path}.end_of_line", s) if "end_of_line" in d else None
        wrong = None
        if "wrong_way_cost" in d:
            wrong = d["wrong_way_cost"]
            if isinstance(wrong, bool) or not isinstance(wrong, int) or not 1 <= wrong <= MAX_WRONG_WAY_COST:
                raise DesignError(f"{path}.wrong_way_cost", f"expected an integer in 1..{MAX_WRONG_WAY_COST} "
                                  f"(times the length of a move across the preferred direction), got {_describe(wrong)}")
            if direction is None:
                raise DesignError(f"{path}.wrong_way_cost", "needs the layer's preferred 'direction' "
                                  "(\"horizontal\" or \"vertical\")")
        out.append(Layer(name=lname, gds=gds, directions=directions, width=width, spacing=spacing,
                         direction=direction, spacing_table=table, min_area=min_area, end_of_line=eol,
                         wrong_way_cost=wrong))
    return tuple(out)


def _end_of_line(value: Any, path: str, s: Any) -> EndOfLine:
    """{"spacing": s, "width": w, "within": d}: LEF SPACING s ENDOFLINE w WITHIN d."""
    d = _obj(value, path, ("spacing", "width"), ("within",), "an end-of-line rule")
    return EndOfLine(spacing=s(_positive(d["spacing"], f"{path}.spacing", "the end-of-line spacing")),
                     width=s(_positive(d["width"], f"{path}.width", "the end-of-line width")),
                     within=s(_non_negative(d.get("within", 0), f"{path}.within", "the within distance")))


def _ascending(value: Any, path: str, what: str) -> list[float]:
    arr = _array(value, path, f"a list of {what}")
    if not arr:
        raise DesignError(path, f"expected at least one of {what}")
    out = [_non_negative(v, f"{path}[{i}]", what) for i, v in enumerate(arr)]
    if out[0] != 0:
        raise DesignError(f"{path}[0]", f"the first of {what} must be 0, got {_fmt(out[0])}")
    for i in range(1, len(out)):
        if out[i] <= out[i - 1]:
            raise DesignError(f"{path}[{i}]", f"{what} must increase, got {_fmt(out[i])} after {_fmt(out[i - 1])}")
    return out


def _spacing_table(value: Any, path: str, s: Any) -> SpacingTable:
    """{"widths": [0, ...], "lengths": [0, ...], "spacings": [[per length] per width]}: LEF
    SPACINGTABLE PARALLELRUNLENGTH ("lengths" may be left out: one column, run length 0)."""
    d = _obj(value, path, ("widths", "spacings"), ("lengths",), "a spacing table")
    widths = _ascending(d["widths"], f"{path}.widths", "widths")
    lengths = _ascending(d.get("lengths", [0]), f"{path}.lengths", "lengths")
    rows = _array(d["spacings"], f"{path}.spacings", "a list of rows, one per width")
    if len(rows) != len(widths):
        raise DesignError(f"{path}.spacings", f"expected {len(widths)} row(s), one per width, got {len(rows)}")
    table = []
    for i, row in enumerate(rows):
        rp = f"{path}.spacings[{i}]"
        row = _array(row, rp, "a row of spacings, one per length")
        if len(row) != len(lengths):
            raise DesignError(rp, f"expected {len(lengths)} spacing(s), one per length, got {len(row)}")
        table.append(tuple(s(_non_negative(v, f"{rp}[{j}]", "a spacing")) for j, v in enumerate(row)))
    return SpacingTable(tuple(s(v) for v in lengths), tuple(s(v) for v in widths), tuple(table))


def _vias(
    data: Mapping[str, Any],
    layers: tuple[Layer, ...],
    wire_width: float,
    s: Any,
    gds_used: dict[tuple[int, int], str],
    raw_rules: dict[str, tuple[float, float]],
) -> tuple[ViaDef, ...]:
    pairs = [(layers[i], layers[i + 1]) for i in range(len(layers) - 1)]
    layer_paths = {layer.name: f"layers[{i}]" for i, layer in enumerate(layers)}
    if "vias" not in data:
        out = []
        for i, (lo, up) in enumerate(pairs):
            gds = (lo.gds[0] + 5, 0)
            vname = f"V{i + 1}"
            if gds[0] > 65535 or gds in gds_used:
                why = "is out of range" if gds[0] > 65535 else f"is used by {gds_used[gds]}"
                raise DesignError(
                    "vias",
                    f"the default via {vname} between {lo.name} and {up.name} would use GDS "
                    f"{gds[0]}/{gds[1]}, which {why}; give 'vias' explicitly",
                )
            if vname in layer_paths:
                raise DesignError(
                    "vias",
                    f"the default via name {vname!r} is also a layer name ({layer_paths[vname]}); "
                    "give 'vias' explicitly",
                )
            gds_used[gds] = f"default via {vname}"
            size = max(raw_rules[lo.name][0], raw_rules[up.name][0])  # the wider of the two wires
            out.append(ViaDef(name=vname, gds=gds, size=s(size), lower=lo.name, upper=up.name))
        return tuple(out)

    arr = _array(data["vias"], "vias", "a list of vias")
    if len(arr) != len(pairs):
        between = ", ".join(f"{lo.name}/{up.name}" for lo, up in pairs) or "none: there is one layer"
        raise DesignError(
            "vias",
            f"expected {len(pairs)} via(s), one per adjacent layer pair bottom to top "
            f"({between}), got {len(arr)}",
        )
    out = []
    seen: dict[str, str] = {}
    for i, item in enumerate(arr):
        path = f"vias[{i}]"
        d = _obj(item, path, ("name", "gds"), ("size", "bottom", "cut", "top", "cut_spacing", "alternates"), "a via")
        vname = _name(d["name"], f"{path}.name", "the via name")
        if vname in seen:
            raise DesignError(f"{path}.name", f"duplicate via name {vname!r} (also {seen[vname]})")
        if vname in layer_paths:
            raise DesignError(
                f"{path}.name", f"via name {vname!r} is also a layer name ({layer_paths[vname]}); names must differ"
            )
        seen[vname] = path
        gds = _gds(d["gds"], f"{path}.gds")
        if gds in gds_used:
            raise DesignError(
                f"{path}.gds", f"GDS {gds[0]}/{gds[1]} is already used by {gds_used[gds]}; each via needs its own"
            )
        gds_used[gds] = path
        lo, up = pairs[i]
        wider = max(raw_rules[lo.name][0], raw_rules[up.name][0])
        size = _positive(d["size"], f"{path}.size", "the via size") if "size" in d else wider
        a = size / 2.0
        rects = {}
        for key in ("bottom", "cut", "top"):
            rects[key] = _rect(d[key], f"{path}.{key}", f"the via's {key} rectangle") if key in d else (-a, -a, a, a)
        given = any(k in d for k in ("bottom", "cut", "top"))
        if not given:  # the `size` shorthand: its metal is at least as wide as the layer's wire
            for key, layer in (("bottom", lo), ("top", up)):
                h = max(size, raw_rules[layer.name][0]) / 2.0
                if h > a:
                    rects[key] = (-h, -h, h, h)
                    given = True
        _check_via_rects(rects, path, lo, up, raw_rules)
        cut_spacing = _non_negative(d["cut_spacing"], f"{path}.cut_spacing", "the cut spacing") \
            if "cut_spacing" in d else 0.0
        alternates = []
        if "alternates" in d:
            apath = f"{path}.alternates"
            for k, alt in enumerate(_array(d["alternates"], apath, "a list of via shapes")):
                ap = f"{apath}[{k}]"
                ad = _obj(alt, ap, ("name", "bottom", "cut", "top"), (), "a via shape")
                aname = _name(ad["name"], f"{ap}.name", "the via name")
                if aname in seen or aname in layer_paths:
                    raise DesignError(f"{ap}.name", f"via name {aname!r} is also used by "
                                      f"{seen.get(aname) or layer_paths[aname]}; names must differ")
                seen[aname] = ap
                arects = {key: _rect(ad[key], f"{ap}.{key}", f"the via's {key} rectangle")
                          for key in ("bottom", "cut", "top")}
                _check_via_rects(arects, ap, lo, up, raw_rules)
                alternates.append(ViaShape(aname, *(tuple(s(v) for v in arects[key])  # type: ignore[arg-type]
                                                    for key in ("bottom", "cut", "top"))))
        out.append(ViaDef(name=vname, gds=gds, size=s(size), lower=lo.name, upper=up.name,
                          bottom=tuple(s(v) for v in rects["bottom"]) if given else None,  # type: ignore[arg-type]
                          cut=tuple(s(v) for v in rects["cut"]) if given else None,  # type: ignore[arg-type]
                          top=tuple(s(v) for v in rects["top"]) if given else None,  # type: ignore[arg-type]
                          cut_spacing=s(cut_spacing), alternates=tuple(alternates)))
    return tuple(out)


def _check_via_rects(rects: dict, path: str, lo: Layer, up: Layer, raw_rules: dict[str, tuple[float, float]]) -> None:
    """A via's metal holds its centre, is at least its layer's wire width, and holds its cut."""
    for key, layer in (("bottom", lo), ("top", up)):
        x0, y0, x1, y1 = rects[key]
        if not (x0 <= 0.0 <= x1 and y0 <= 0.0 <= y1):
            raise DesignError(f"{path}.{key}", f"the {key} metal {_die_text(rects[key])} must contain the "
                              "via centre (0, 0), where the wires meet it")
        w_layer = raw_rules[layer.name][0]
        if min(x1 - x0, y1 - y0) < w_layer * (1.0 - 1e-9):
            raise DesignError(f"{path}.{key}", f"the {key} metal {_die_text(rects[key])} is narrower than "
                              f"{layer.name}'s wire width {_fmt(w_layer)}")
        c = rects["cut"]
        if not (x0 <= c[0] and y0 <= c[1] and c[2] <= x1 and c[3] <= y1):
            raise DesignError(f"{path}.cut", f"the cut {_die_text(c)} is not inside the {key} metal "
                              f"{_die_text(rects[key])}")


def _layer_ref(value: Any, path: str, layer_names: set[str], names_text: str) -> str:
    lname = _string(value, path, "a layer name")
    if lname not in layer_names:
        raise DesignError(path, f"unknown layer {lname!r}; the layers are: {names_text}")
    return lname


def _one_of(d: Mapping[str, Any], path: str, keys: tuple[str, ...], what: str) -> str:
    present = [k for k in keys if k in d]
    if len(present) != 1:
        if not present:
            got = "neither" if len(keys) == 2 else "none"
        else:
            got = "both" if len(present) == 2 and len(keys) == 2 else " and ".join(map(repr, present))
        options = ", ".join(map(repr, keys[:-1])) + f" or {keys[-1]!r}"
        raise DesignError(path, f"{what} needs exactly one of {options}, got {got}")
    return present[0]


def _obstacle(item: Any, path: str, layer_names: set[str], names_text: str, s: Any) -> Obstacle:
    d = _obj(item, path, (), ("rect", "polygon", "layer"), "an obstacle")
    kind = _one_of(d, path, ("rect", "polygon"), "an obstacle")
    layer = None
    if d.get("layer") is not None:
        layer = _layer_ref(d["layer"], f"{path}.layer", layer_names, names_text)
    if kind == "rect":
        x0, y0, x1, y1 = _rect(d["rect"], f"{path}.rect")
        poly = box(s(x0), s(y0), s(x1), s(y1))
    else:
        ppath = f"{path}.polygon"
        arr = _array(d["polygon"], ppath, "a polygon [[x, y], ...]")
        pts = [_point(p, f"{ppath}[{k}]") for k, p in enumerate(arr)]
        if len(pts) >= 2 and pts[0] == pts[-1]:
            pts = pts[:-1]  # an explicitly closed ring: drop the repeated first point
        if len(pts) < 3:
            raise DesignError(ppath, f"a polygon needs at least 3 distinct points, got {len(pts)}")
        raw = Polygon(pts)
        if not raw.is_valid or raw.area <= 0:
            why = explain_validity(raw) if not raw.is_valid else "zero area"
            raise DesignError(ppath, f"invalid polygon ({why}); expected a simple, non-self-intersecting ring")
        poly = Polygon([(s(x), s(y)) for x, y in pts])
        if not poly.is_valid:  # only conceivable through rounding in the nm -> um conversion
            raise DesignError(ppath, f"invalid polygon after unit conversion ({explain_validity(poly)})")
    x0, y0, x1, y1 = poly.bounds
    if max(abs(x0), abs(y0), abs(x1), abs(y1)) > MAX_COORD_UM:
        raise DesignError(path, f"coordinates beyond the +-{MAX_COORD_UM:g} um that GDS and DEF "
                          "(nanometres, 32-bit) can hold")
    return Obstacle(polygon=poly, layer=layer, path=path)


def _pin(
    item: Any,
    path: str,
    die: tuple[float, float, float, float],
    default_layer: str,
    layer_names: set[str],
    names_text: str,
    s: Any,
    half_widths: Mapping[str, float],
    from_layout: "_LayoutObstacles | None" = None,
) -> tuple[Pin, tuple[float, float, float, float]]:
    d = _obj(item, path, (), ("at", "rect", "label", "layer"), "a pin")
    kind = _one_of(d, path, ("at", "rect", "label"), "a pin")
    layer = default_layer
    if "layer" in d:
        layer = _layer_ref(d["layer"], f"{path}.layer", layer_names, names_text)
    if kind == "label":
        lpath = f"{path}.label"
        label = _string(d["label"], lpath, "a text label of the obstacles_from layout")
        if from_layout is None:
            raise DesignError(lpath, "a label pin takes its shape from the layout of "
                              "'obstacles_from', which this design does not have")
        rect = from_layout.label_pin(label, layer, lpath)
        raw = tuple(v / s(1.0) for v in rect)
        if not _inside(*raw, die):
            raise DesignError(lpath, f"the shape under label {label!r}, {_die_text(raw)}, "
                              f"is not inside the die {_die_text(die)}")
        return Pin(layer=layer, rect=rect, path=path), raw  # type: ignore[return-value]
    if kind == "at":
        x, y = _point(d["at"], f"{path}.at")
        if not _inside(x, y, x, y, die):
            raise DesignError(
                f"{path}.at", f"pin at ({_fmt(x)}, {_fmt(y)}) is outside the die {_die_text(die)}"
            )
        # a point pin is a disc of the wire width: it must not stick out of the die
        half_width = half_widths[layer]
        hw = half_width - 1e-9 * max(1.0, abs(half_width))
        if not _inside(x - hw, y - hw, x + hw, y + hw, die):
            raise DesignError(
                f"{path}.at",
                f"pin at ({_fmt(x)}, {_fmt(y)}) is closer than half the wire width "
                f"({_fmt(half_width)}) to the edge of the die {_die_text(die)}: its wire would leave the die",
            )
        return Pin(layer=layer, at=(s(x), s(y)), path=path), (x, y, x, y)
    x0, y0, x1, y1 = _rect(d["rect"], f"{path}.rect", "a pin rectangle")
    if not _inside(x0, y0, x1, y1, die):
        raise DesignError(
            f"{path}.rect",
            f"pin rectangle {_die_text((x0, y0, x1, y1))} is not inside the die {_die_text(die)}",
        )
    return Pin(layer=layer, rect=(s(x0), s(y0), s(x1), s(y1)), path=path), (x0, y0, x1, y1)


def _check_pins_clear_of_obstacles(nets: list[Net], obstacles: list[Obstacle],
                                   radii: Mapping[str, float]) -> None:
    """No obstacle may cover a pin: a point pin's copper (a disc of wire_width / 2) or part
    of a rect pin's area under an obstacle on the pin's layer is a design error."""
    if not obstacles:
        return
    tree = shapely.STRtree([ob.polygon for ob in obstacles])
    for net in nets:
        for pin in net.pins:
            geom = Point(pin.at) if pin.at is not None else box(*pin.rect)  # type: ignore[misc]
            radius = radii[pin.layer]
            for k in sorted(int(k) for k in tree.query(geom, predicate="dwithin", distance=radius)):
                ob = obstacles[k]
                if ob.layer is not None and ob.layer != pin.layer:
                    continue
                if pin.at is not None:
                    bad = ob.polygon.distance(geom) < radius * (1.0 - 1e-9)
                else:
                    bad = ob.polygon.intersection(geom).area > 1e-12
                if bad:
                    where = f"on {pin.layer}" if ob.layer is not None else "on every layer"
                    raise DesignError(pin.path, f"the pin is covered by {ob.path} ({where}); an obstacle "
                                      "may not overlap a pin's copper: move the pin or cut it out of "
                                      "the obstacle")


def _check_pin_collisions(
    boxes: list[tuple[str, tuple[float, float, float, float], int, str]],
    net_of_pin: dict[str, str],
) -> None:
    """Pins of different nets on the same layer must not touch or overlap.

    A sweep over x; reports the collision whose later pin (in file order) comes first, so
    the message does not depend on the sweep order.
    """
    order = {entry[3]: k for k, entry in enumerate(boxes)}
    by_layer: dict[str, list[tuple[str, tuple[float, float, float, float], int, str]]] = {}
    for entry in boxes:
        by_layer.setdefault(entry[0], []).append(entry)
    worst: tuple[int, str, str, str] | None = None
    for layer, entries in by_layer.items():
        entries.sort(key=lambda e: e[1][0])
        for a_i, a in enumerate(entries):
            ax0, ay0, ax1, ay1 = a[1]
            for b in entries[a_i + 1 :]:
                bx0, by0, bx1, by1 = b[1]
                if bx0 > ax1:
                    break
                if a[2] == b[2] or by0 > ay1 or by1 < ay0:
                    continue
                first, later = (a, b) if order[a[3]] < order[b[3]] else (b, a)
                key = (order[later[3]], later[3], first[3], layer)
                if worst is None or key < worst:
                    worst = key
    if worst is not None:
        _, later_path, first_path, layer = worst
        raise DesignError(
            later_path,
            f"pin of net {net_of_pin[later_path]!r} touches or overlaps {first_path} of net "
            f"{net_of_pin[first_path]!r} on layer {layer}; pins of different nets on one layer "
            "must be apart",
        )


# --------------------------------------------------------------------------- obstacles_from

_LAYER_PAIR_RE = re.compile(r"(\d+)/(\d+)")


class _LayoutObstacles:
    """`obstacles_from`: the JSON checked and the layout read (`layout.LayoutFile`).

    Label pins claim their shapes first (`label_pin`); `obstacles` then merges each mapped
    layout layer, minus the claimed pin rectangles on the same routing layer, into
    `Obstacle`s with the path ``obstacles_from[L/D]#k``.
    """

    def __init__(self, value: Any, source: str | None, layer_names: set[str], names_text: str,
                 s: Any) -> None:
        path = "obstacles_from"
        d = _obj(value, path, ("file", "layers"), ("cell", "offset"), "the layout to take obstacles from")
        fpath = f"{path}.file"
        fname = _string(d["file"], fpath, "a layout file name")
        if not fname:
            raise DesignError(fpath, "expected a GDS or OASIS file name, got an empty string")
        base = os.path.dirname(os.path.abspath(source)) if source is not None else os.getcwd()
        full = os.path.normpath(os.path.join(base, fname))
        cell = None
        if d.get("cell") is not None:
            cell = _string(d["cell"], f"{path}.cell", "a cell name")
            if not cell:
                raise DesignError(f"{path}.cell", "expected a cell name, got an empty string")
        offset = (0.0, 0.0)
        if "offset" in d:
            ox, oy = _point(d["offset"], f"{path}.offset")
            offset = (s(ox), s(oy))
            if max(abs(offset[0]), abs(offset[1])) > MAX_COORD_UM:
                raise DesignError(f"{path}.offset", f"offset ({_fmt(ox)}, {_fmt(oy)}) is beyond the "
                                  f"+-{MAX_COORD_UM:g} um that GDS and DEF coordinates can hold")

        lpath = f"{path}.layers"
        layers = d["layers"]
        if not isinstance(layers, Mapping):
            raise DesignError(lpath, 'expected an object mapping layout layers to routing layers, '
                              f'e.g. {{"1/0": "M1", "3/0": "*"}}, got {_describe(layers)}')
        if not layers:
            raise DesignError(lpath, "expected at least one layout layer to take obstacles from")
        for key in getattr(layers, "duplicates", ()):
            raise DesignError(_key_path(lpath, key), f"key {key!r} is given more than once")
        self.map: list[tuple[str, tuple[int, int], str | None]] = []  # (JSON path, (L, D), layer)
        seen: dict[tuple[int, int], str] = {}
        for key, target in layers.items():
            kpath = _key_path(lpath, str(key))
            m = _LAYER_PAIR_RE.fullmatch(key) if isinstance(key, str) else None
            if m is None or int(m.group(1)) > 65535 or int(m.group(2)) > 65535:
                raise DesignError(kpath, f'expected a layout layer "LAYER/DATATYPE" of two integers in '
                                  f'0..65535, like "1/0", got {_describe(key)}')
            pair = (int(m.group(1)), int(m.group(2)))
            if pair in seen:
                raise DesignError(kpath, f"layout layer {pair[0]}/{pair[1]} is also given as {seen[pair]}")
            seen[pair] = kpath
            if target is None or target == "*":
                layer = None
            else:
                layer = _layer_ref(target, kpath, layer_names, names_text + ' (or "*" for all)')
            self.map.append((kpath, pair, layer))

        self.file = LayoutFile(full, cell, fpath, f"{path}.cell", offset)
        self.regions = {}
        self.texts = {}
        for kpath, pair, _ in self.map:
            self.regions[pair] = self.file.region(pair)
            self.texts[pair] = self.file.texts(pair)
            if self.regions[pair].is_empty() and not self.texts[pair]:
                have = self.file.layers_with_shapes()
                raise DesignError(kpath, f"layout layer {pair[0]}/{pair[1]} has no shapes in cell "
                                  f"{self.file.cell.name!r} of {self.file.label!r} (layers with shapes: "
                                  f"{', '.join(have) or 'none'})")
        self.pin_boxes: dict[str, list] = {}  # routing layer -> claimed pin boxes (dbu)

    def label_pin(self, label: str, layer: str, path: str) -> tuple[float, float, float, float]:
        """The rectangle (um) of the shape under the one text `label` on a layout layer
        mapped to routing layer `layer`; claimed, so it is not an obstacle."""
        mine = [(pair, kpath) for kpath, pair, lay in self.map if lay == layer]
        if not mine:
            raise DesignError(path, f"no layout layer in obstacles_from.layers is mapped to {layer}, "
                              f"so no label can make a pin on it")
        keys = ", ".join(f"{a}/{b}" for (a, b), _ in mine)
        hits = [(pair, x, y) for pair, _ in mine for text, x, y in self.texts[pair] if text == label]
        where = f"in cell {self.file.cell.name!r} of {self.file.label!r}"
        if not hits:
            raise DesignError(path, f"no text {label!r} on layout layer(s) {keys} (mapped to {layer}) {where}")
        um = self.file.um
        if len(hits) > 1:
            at = ", ".join(f"({_fmt(um(x))}, {_fmt(um(y))})" for _, x, y in hits[:4])
            raise DesignError(path, f"text {label!r} occurs {len(hits)} times on layout layer(s) {keys} "
                              f"{where} (at {at}{', ...' if len(hits) > 4 else ''}); a label pin needs "
                              "exactly one")
        pair, x, y = hits[0]
        under = self.file.shapes_under(self.regions[pair], x, y)
        if not under:
            raise DesignError(path, f"no shape under the text {label!r} at ({_fmt(um(x))}, {_fmt(um(y))}) "
                              f"on layout layer {pair[0]}/{pair[1]}")
        poly = min(under, key=lambda q: (q.area(), q.bbox().left, q.bbox().bottom, q.bbox().right,
                                         q.bbox().top))
        if not poly.is_box():
            raise DesignError(path, f"the shape under the text {label!r} on layout layer {pair[0]}/{pair[1]} "
                              f"is not a rectangle ({poly.num_points()} corners); a pin is a rectangle")
        self.pin_boxes.setdefault(layer, []).append(poly.bbox())
        return self.file.box_um(poly.bbox())

    def obstacles(self) -> list[Obstacle]:
        """Every mapped layout layer, merged, as obstacles (label pins cut out)."""
        out: list[Obstacle] = []
        for kpath, pair, layer in self.map:
            region = self.regions[pair]
            if layer in self.pin_boxes:
                region = self.file.without(region, self.pin_boxes[layer])
            for k, poly in enumerate(self.file.polygons(region)):
                if max(abs(v) for v in poly.bounds) > MAX_COORD_UM:
                    raise DesignError(kpath, f"layout layer {pair[0]}/{pair[1]} has coordinates beyond "
                                      f"the +-{MAX_COORD_UM:g} um that GDS and DEF (nanometres, 32-bit) can hold")
                out.append(Obstacle(polygon=poly, layer=layer, path=f"obstacles_from[{pair[0]}/{pair[1]}]#{k}"))
        return out
