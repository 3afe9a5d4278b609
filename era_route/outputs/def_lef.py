"""LEF 5.8 technology and DEF 5.8 routing writers.

`write_lef(design, path)` writes the technology: `UNITS DATABASE MICRONS 1000`,
`MANUFACTURINGGRID 0.001`, one `TYPE ROUTING` layer per design layer (bottom to top,
`DIRECTION` from the layer's `directions` when that is "horizontal" or "vertical", else
alternating HORIZONTAL / VERTICAL starting with HORIZONTAL, `PITCH` = grid
pitch, `WIDTH` = wire width, `SPACING` = spacing), a `TYPE CUT` layer `<via>_CUT` between
each pair of adjacent routing layers, and for every via a fixed `VIA <name> DEFAULT` with a
square `RECT` of the via size on the lower layer, the cut layer and the upper layer.

`write_def(result, path)` writes `DESIGN`, `UNITS DISTANCE MICRONS 1000`, `DIEAREA` and a
`NETS` section in result order. Every routed net gets `+ ROUTED <layer> ( x y 0 ) ( x * 0 ) ...`
for its first wire and `NEW <layer> ...` for each further wire, then
`NEW <lower layer> ( x y ) <via>` for each via. A failed net is written as `- name ;`
without routing. No PINS or COMPONENTS section is written (net terminals are not cell
pins). Coordinates are DEF units (1 nm), rounded exactly like the GDS writer (`to_dbu`),
so the DEF and GDS centrelines agree to the nanometre. `*` repeats the previous point's
coordinate (used for horizontal and vertical segments); 45-degree segments are legal
DEF. Wires use the LEF default width. Every point has an explicit extension of 0, so
the orthogonal pieces end flat at their nodes, inside the round ends of the GDS (DEF's
default half-width square extension would reach beyond them and could break the spacing
the router kept). KLayout's reader draws a 45-degree piece with octagonal ends whatever
the extension: those reach at most 8 % of half a width (1/cos 22.5 deg) beyond the round
end, and the router keeps its spacing at them too (`era_route.raster`).

Net names are written verbatim unless they contain whitespace, ``;``, ``(``, ``)``,
``*`` or ``-`` at the start, which DEF cannot express; those characters are replaced by
``_`` (see `def_name`).

Quirks found with KLayout's LEF/DEF reader (0.30):

* By default (`read_lef_with_def = True`) it also reads every ``*.lef`` file in the DEF's
  directory; when `lef_files` is given as well, the same LEF can be read twice. Set
  `read_lef_with_def = False` and pass `lef_files` (absolute paths; relative ones are
  resolved against the DEF's directory, not the working directory, unless
  `paths_relative_to_cwd` is set). `LoadLayoutOptions.lefdef_config` returns a copy:
  modify it and assign it back.
* Vias are placed as instances of via cells (named `VIA_<name>` by default), so use a
  recursive shape iterator (`cell.begin_shapes_rec`) or flatten to see via geometry.
* Without a layer map, layers come out named by LEF layer name (no GDS numbers); routing
  and via metal land on the same layer unless `routing_suffix` / `via_geometry_suffix`
  are set.
* A segment at any other angle than 0, 45 or 90 degrees (DEF `ROUTED` allows only those)
  comes out as a polygon with wide octagonal ends. The router never makes one: a stub
  from an off-grid pin is one or two such pieces, exact in nanometres.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from ..model import Design
from ..result import RoutingResult
from .atomic import atomic_write
from .gds import to_dbu

__all__ = ["write_lef", "write_def", "lef_text", "def_text", "cut_layer_name", "def_name"]

_BAD = re.compile(r"[\s;()]")


def def_name(name: str) -> str:
    """`name` made safe for LEF/DEF (whitespace, ';' and parentheses become '_')."""
    out = _BAD.sub("_", name)
    if out.startswith("-") or out.startswith("*") or not out:
        out = "_" + out
    return out


def cut_layer_name(via_name: str) -> str:
    return f"{via_name}_CUT"


def _um(v: float) -> str:
    """A length in um as LEF text: rounded to the 0.001 um manufacturing grid, no trailing 0."""
    n = to_dbu(v)
    sign = "-" if n < 0 else ""
    n = abs(n)
    whole, frac = divmod(n, 1000)
    return f"{sign}{whole}" if frac == 0 else f"{sign}{whole}.{frac:03d}".rstrip("0")


def _half_square(size: float) -> tuple[int, int]:
    """(lo, hi) offsets in dbu of a square of `size`, as the GDS writer draws it."""
    s = to_dbu(size)
    return -(s // 2), s - s // 2


def _lef_direction(directions: str, i: int) -> str:
    """LEF DIRECTION of layer i: its own rule when it has one ("horizontal" / "vertical"),
    else alternating HORIZONTAL / VERTICAL from the bottom layer."""
    if directions in ("horizontal", "vertical"):
        return directions.upper()
    return "HORIZONTAL" if i % 2 == 0 else "VERTICAL"


def lef_text(design: Design) -> str:
    r = design.rules
    out = [
        "VERSION 5.8 ;",
        'BUSBITCHARS "[]" ;',
        'DIVIDERCHAR "/" ;',
        "",
        "UNITS",
        "  DATABASE MICRONS 1000 ;",
        "END UNITS",
        "",
        "MANUFACTURINGGRID 0.001 ;",
        "",
    ]
    via_between = {}
    for via in design.vias:
        via_between[(via.lower, via.upper)] = via
    for i, layer in enumerate(design.layers):
        name = def_name(layer.name)
        out += [
            f"LAYER {name}",
            "  TYPE ROUTING ;",
            f"  DIRECTION {_lef_direction(layer.directions, i)} ;",
            f"  PITCH {_um(design.grid.pitch)} ;",
            f"  WIDTH {_um(r.wire_width)} ;",
            f"  SPACING {_um(r.spacing)} ;",
            f"END {name}",
            "",
        ]
        if i + 1 < len(design.layers):
            nxt = design.layers[i + 1].name
            via = via_between.get((layer.name, nxt)) or via_between.get((nxt, layer.name))
            if via is not None:
                cut = def_name(cut_layer_name(via.name))
                out += [f"LAYER {cut}", "  TYPE CUT ;", f"  SPACING {_um(r.spacing)} ;", f"END {cut}", ""]
    for via in design.vias:
        lo, hi = _half_square(via.size)
        rect = f"    RECT {_um(lo * 0.001)} {_um(lo * 0.001)} {_um(hi * 0.001)} {_um(hi * 0.001)} ;"
        name = def_name(via.name)
        out += [f"VIA {name} DEFAULT"]
        for lname in (def_name(via.lower), def_name(cut_layer_name(via.name)), def_name(via.upper)):
            out += [f"  LAYER {lname} ;", rect]
        out += [f"END {name}", ""]
    out += ["END LIBRARY", ""]
    return "\n".join(out)


def points_text(points, to_units=to_dbu) -> tuple[str, int]:
    """DEF point list ( x y 0 ) ( * y 0 ) ..., consecutive duplicates dropped.

    Every point carries an explicit extension of 0: DEF's default extends a wire by half its
    width past each point with square corners, which reaches beyond the router's round ends
    (and can break the spacing the router kept); with 0 the wire ends at the node, inside
    the round end the router and the GDS use."""
    pts: list[tuple[int, int]] = []
    for x, y in points:
        q = (to_units(x), to_units(y))
        if not pts or pts[-1] != q:
            pts.append(q)
    parts = []
    prev = None
    for x, y in pts:
        if prev is None:
            parts.append(f"( {x} {y} 0 )")
        else:
            xs = "*" if x == prev[0] else str(x)
            ys = "*" if y == prev[1] else str(y)
            parts.append(f"( {xs} {ys} 0 )")
        prev = (x, y)
    return " ".join(parts), len(pts)


def def_text(result: RoutingResult) -> str:
    design = result.design
    x0, y0, x1, y1 = (to_dbu(v) for v in design.die)
    out = [
        "VERSION 5.8 ;",
        'DIVIDERCHAR "/" ;',
        'BUSBITCHARS "[]" ;',
        f"DESIGN {def_name(design.name)} ;",
        "UNITS DISTANCE MICRONS 1000 ;",
        "",
        f"DIEAREA ( {x0} {y0} ) ( {x1} {y1} ) ;",
        "",
        f"NETS {len(result.nets)} ;",
    ]
    for nr in result.nets:
        out.append(f"  - {def_name(nr.name)}")
        pieces: list[str] = []
        if nr.status == "routed":
            for wire in nr.wires:
                text, n = points_text(wire.points)
                if n < 2:
                    continue
                pieces.append(f"{def_name(wire.layer)} {text}")
            for via in nr.vias:
                vd = design.vias[via.index]
                pieces.append(f"{def_name(vd.lower)} ( {to_dbu(via.x)} {to_dbu(via.y)} ) {def_name(vd.name)}")
        for k, piece in enumerate(pieces):
            out.append(f"    {'+ ROUTED' if k == 0 else '  NEW'} {piece}")
        out[-1] += " ;"
    out += ["END NETS", "", "END DESIGN", ""]
    return "\n".join(out)


def write_lef(design: Design, path: str | os.PathLike[str]) -> Path:
    """Write the LEF technology of `design` to `path` (atomically)."""
    return atomic_write(path, lef_text(design))


def write_def(result: RoutingResult, path: str | os.PathLike[str]) -> Path:
    """Write the DEF of `result` to `path` (atomically); pair it with `write_lef`."""
    return atomic_write(path, def_text(result))
