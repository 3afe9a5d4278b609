"""LEF 5.8 technology and DEF 5.8 routing writers.

`write_lef(design, path)` writes the technology, read from `era_route.tech.Tech`:
`UNITS DATABASE MICRONS 1000`, `MANUFACTURINGGRID 0.001`, one `TYPE ROUTING` layer per
design layer (bottom to top) with

* `DIRECTION`: the layer's preferred `direction` where it gives one, else its
  `directions` when that is "horizontal" or "vertical", else alternating HORIZONTAL /
  VERTICAL starting with HORIZONTAL;
* `PITCH` = grid pitch, `WIDTH` = the layer's wire width, `SPACING` = the layer's own
  minimum spacing (`layers[i].spacing`, else `rules.spacing`);
* where the layer has a `spacing_table`, a `SPACINGTABLE PARALLELRUNLENGTH` block with
  its lengths, and one `WIDTH w s0 s1 ...` row per width;

a `TYPE CUT` layer `<via>_CUT` between each pair of adjacent routing layers (with
`SPACING` = the via's `cut_spacing` when that is > 0), and for every via a fixed
`VIA <name> DEFAULT` with its three real rectangles relative to the via centre: the
bottom metal as a `RECT` on the lower routing layer, the cut on the cut layer and the top
metal on the upper routing layer (each coordinate rounded to the nanometre, as the GDS
writer's `via_box` does, so the DEF + LEF via equals the GDS via).

`write_def(result, path)` writes `DESIGN`, `UNITS DISTANCE MICRONS 1000`, `DIEAREA` and a
`NETS` section in result order. Every routed net gets `+ ROUTED <layer> ( x y 0 ) ( x * 0 ) ...`
for its first wire and `NEW <layer> ...` for each further wire, then
`NEW <lower layer> ( x y ) <via>` for each via (the pair's via or, for a pin-access via,
an alternate shape of it: `Tech.via(index, alt)`). A
failed net is written as `- name ;` without routing. No PINS or COMPONENTS section is written (net terminals are not cell
pins). Coordinates are DEF units (1 nm), rounded exactly like the GDS writer (`to_dbu`),
so the DEF and GDS centrelines agree to the nanometre. `*` repeats the previous point's
coordinate (used for horizontal and vertical segments); 45-degree segments are legal
DEF. Wires use the LEF default width of their layer (its own wire width: no per-wire
width is written). Every point has an explicit extension of 0, so the orthogonal pieces
end flat at their nodes, inside the round ends of the GDS (DEF's default half-width
square extension would reach beyond them and could break the spacing the router kept). KLayout's reader draws a 45-degree piece with octagonal ends whatever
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
  are set. The via metal is in the via cells (instances in the top cell, without the
  net property), the wires are top-cell shapes carrying it.
* A segment at any other angle than 0, 45 or 90 degrees (DEF `ROUTED` allows only those)
  comes out as a polygon with wide octagonal ends. The router never makes one: a stub
  from an off-grid pin is one or two such pieces, exact in nanometres.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from ..model import Design, Layer, Rect, SpacingTable
from ..result import RoutingResult
from ..tech import Tech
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


def _lef_direction(layer: Layer, i: int) -> str:
    """LEF DIRECTION of layer i: its preferred `direction` when it gives one, else its own
    rule when `directions` is "horizontal" / "vertical", else alternating HORIZONTAL /
    VERTICAL from the bottom layer."""
    if layer.direction in ("horizontal", "vertical"):
        return layer.direction.upper()
    if layer.directions in ("horizontal", "vertical"):
        return layer.directions.upper()
    return "HORIZONTAL" if i % 2 == 0 else "VERTICAL"


def _rect_text(r: Rect) -> str:
    return f"    RECT {_um(r[0])} {_um(r[1])} {_um(r[2])} {_um(r[3])} ;"


def _spacing_table_lines(table: SpacingTable) -> list[str]:
    """LEF 5.8 ``SPACINGTABLE PARALLELRUNLENGTH`` of `table` (one ``WIDTH`` row per width)."""
    lines = ["  SPACINGTABLE", "    PARALLELRUNLENGTH " + " ".join(_um(v) for v in table.lengths)]
    for w, row in zip(table.widths, table.spacings):
        lines.append(f"    WIDTH {_um(w)} " + " ".join(_um(v) for v in row))
    lines[-1] += " ;"
    return lines


def lef_text(design: Design) -> str:
    r = design.rules
    tech = Tech.of(design)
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
    for i, layer in enumerate(design.layers):
        lt = tech.layers[i]
        name = def_name(layer.name)
        own_spacing = r.spacing if layer.spacing is None else layer.spacing
        out += [
            f"LAYER {name}",
            "  TYPE ROUTING ;",
            f"  DIRECTION {_lef_direction(layer, i)} ;",
            f"  PITCH {_um(design.grid.pitch)} ;",
            f"  WIDTH {_um(lt.width)} ;",
            f"  SPACING {_um(own_spacing)} ;",
        ]
        if layer.spacing_table is not None:
            out += _spacing_table_lines(layer.spacing_table)
        out += [f"END {name}", ""]
        via = tech.via(i)
        if via is not None:
            cut = def_name(cut_layer_name(via.name))
            out += [f"LAYER {cut}", "  TYPE CUT ;"]
            if via.cut_spacing > 0:
                out += [f"  SPACING {_um(via.cut_spacing)} ;"]
            out += [f"END {cut}", ""]
    for main in tech.vias:
        for via in () if main is None else (main, *main.alternates):
            name = def_name(via.name)
            out += [f"VIA {name}{' DEFAULT' if via.alt == 0 else ''}"]
            for lname, rect in (
                (design.layers[via.lower].name, via.bottom),
                (cut_layer_name(main.name), via.cut),
                (design.layers[via.upper].name, via.top),
            ):
                out += [f"  LAYER {def_name(lname)} ;", _rect_text(rect)]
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
    tech = Tech.of(design)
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
                vt = tech.via(via.index, via.alt)
                if vt is None:
                    raise ValueError(f"net {nr.name}: a via at ({via.x}, {via.y}) on layer pair "
                                     f"{via.index}, which has no via")
                lower = design.layers[vt.lower].name
                pieces.append(f"{def_name(lower)} ( {to_dbu(via.x)} {to_dbu(via.y)} ) {def_name(vt.name)}")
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
