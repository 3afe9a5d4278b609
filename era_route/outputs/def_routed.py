"""The routed DEF of an imported design: the input DEF, byte for byte, plus the wiring.

`routed_def_text(result)` copies the DEF text `load_def` read and adds, inside the NETS
section, to the entry of every routed net (before its closing ``;``):

    + ROUTED <layer> ( x y ) ( x y ) ...          the first wire
      NEW <layer> ( x y ) ( x y ) ...             each further wire (pin stubs included)
      NEW <layer> ( x y 0 ) ( x y 0 )             a via's patch (below)
      NEW <lower layer> ( x y ) <LEF via name>    each via

Coordinates are in the input's DEF units (nodes lie on the DEF grid, so they are exact);
the points of a wire are its corners, consecutive points differ by a horizontal, vertical
or 45-degree step (a pin stub from the edge of a pin too small for a node may be at
another angle; KLayout reads it as written). Each via is written by the name of the LEF
VIA definition the importer chose for its layer pair (`DefSource.via_names`; a pin-access
via of an alternate shape by that LEF via's own name), so a reader
of the DEF with the input LEFs draws the real via: its bottom metal, cut and top metal.
A pair with no fixed LEF via has a via the importer made from a VIARULE GENERATE
(`DefSource.generated_vias`); the ones the routing uses are defined in the DEF's ``VIAS``
section (added to it, or a new section before ``COMPONENTS``) as ``+ RECT`` shapes. A LEF
via whose metal on a layer is narrower than that layer's wire is modelled wider (the
importer's warning); a flush wire of the layer's width over the widened rect covers it, so
the DEF draws what the router kept clear and the GDS draws (`DefSource.via_patches`). Wires
take their layer's LEF default WIDTH, which is the model's width of that layer. Nothing
else of the input changes: failed nets, special nets and nets that already had wiring keep
their entries as written, and net names keep the input's spelling (DEF escapes included:
the design holds the names as the DEF writes them).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from ..result import RoutingResult
from ..tech import Tech
from .atomic import atomic_write
from .def_lef import points_text

__all__ = ["routed_def_text", "write_routed_def"]

_SECTION = re.compile(r"^[ \t]*NETS[ \t]+\d+[ \t]*;", re.MULTILINE)
_END = re.compile(r"^[ \t]*END[ \t]+NETS\b", re.MULTILINE)
_TOKEN = re.compile(r'"[^"]*"|;|[^\s;]+')
_VIAS = re.compile(r"^([ \t]*VIAS[ \t]+)(\d+)([ \t]*;)", re.MULTILINE)
_END_VIAS = re.compile(r"^[ \t]*END[ \t]+VIAS\b", re.MULTILINE)
_COMPONENTS = re.compile(r"^[ \t]*COMPONENTS[ \t]+\d+[ \t]*;", re.MULTILINE)


def _net_ends(text: str, start: int, end: int) -> dict[str, int]:
    """Net name -> offset of the ';' closing its NETS entry, for the entries in [start, end)."""
    out: dict[str, int] = {}
    name = None
    expect_name = False
    pos = start
    for line in text[start:end].splitlines(keepends=True):
        for m in _TOKEN.finditer(line):
            tok = m.group()
            if tok.startswith("#"):
                break
            if expect_name:
                name = tok
                expect_name = False
            elif tok == "-" and name is None:
                expect_name = True
            elif tok == ";":
                if name is not None:
                    out.setdefault(name, pos + m.start())
                name = None
        pos += len(line)
    return out


def _wiring(result: RoutingResult, nr, src, used: set[int]) -> list[str]:
    units, via_names = src.units, src.via_names

    def u(v: float) -> int:
        return int(round(v * units))

    tech = Tech.of(result.design)
    patches: dict[tuple[int, int], list[tuple[str, tuple[float, float, float, float]]]] = {}
    for pair, alt, layer, rect in src.via_patches:
        patches.setdefault((pair, alt), []).append((layer, rect))
    pieces: list[str] = []
    for wire in nr.wires:
        text, n = points_text(wire.points, u)  # flat ends (extension 0), as in every DEF we write
        if n >= 2:
            pieces.append(f"{wire.layer} {text}")
    for via in nr.vias:
        for layer, r in patches.get((via.index, via.alt), ()):
            pieces.append(f"{layer} {points_text(_patch_points(r, via.x, via.y), u)[0]}")
    for via in nr.vias:
        if via.alt:  # an alternate shape: a fixed LEF via, by its own name
            name = tech.via(via.index, via.alt).name
        else:
            used.add(via.index)
            name = via_names[via.index]
        pieces.append(f"{tech.layers[via.index].name} ( {u(via.x)} {u(via.y)} ) {name}")
    return pieces


def _patch_points(r, x: float, y: float) -> list[tuple[float, float]]:
    """The ends of a flush wire of the layer's width that covers a via's widened metal `r`
    (about the via at (x, y); its shorter side is the layer's width): along its longer side,
    through its centre."""
    x0, y0, x1, y1 = x + r[0], y + r[1], x + r[2], y + r[3]
    if x1 - x0 >= y1 - y0:
        return [(x0, (y0 + y1) / 2.0), (x1, (y0 + y1) / 2.0)]
    return [((x0 + x1) / 2.0, y0), ((x0 + x1) / 2.0, y1)]


def _vias_piece(src, used: set[int]) -> list[tuple[str, str]]:
    """(name, DEF VIAS entry) of each generated via the routing uses."""
    gen = dict(src.generated_vias)
    out = []
    for idx in sorted(used):
        name = src.via_names[idx]
        if name not in gen:
            continue
        rects = " ".join(f"+ RECT {lay} ( {round(r[0] * src.units)} {round(r[1] * src.units)} ) "
                         f"( {round(r[2] * src.units)} {round(r[3] * src.units)} )" for lay, r in gen[name])
        out.append((name, f"- {name} {rects} ;"))
    return out


def routed_def_text(result: RoutingResult) -> str:
    """The input DEF with `+ ROUTED` wiring added to the NETS entries of the routed nets."""
    design = result.design
    src = getattr(design, "imported", None)
    if src is None:
        raise ValueError("routed_def_text needs a design imported with load_def")
    text = src.text
    m = _SECTION.search(text)
    if m is None:
        raise ValueError("the input DEF has no NETS section")
    e = _END.search(text, m.end())
    if e is None:
        raise ValueError("the input DEF's NETS section has no END NETS")
    ends = _net_ends(text, m.end(), e.start())
    edits: list[tuple[int, int, str]] = []  # (offset, length replaced, new text)
    used: set[int] = set()
    for nr in result.nets:
        if nr.status != "routed":
            continue
        at = ends.get(nr.name)
        if at is None:
            raise ValueError(f"net {nr.name!r} has no entry in the input DEF's NETS section")
        pieces = _wiring(result, nr, src, used)
        if not pieces:
            continue
        lines = [f"  + ROUTED {pieces[0]}"] + [f"    NEW {p}" for p in pieces[1:]]
        edits.append((at, 0, "\n" + "\n".join(lines) + "\n  "))
    defs = _vias_piece(src, used) if getattr(src, "generated_vias", ()) else []
    if defs:
        body = "".join(f"{entry}\n" for _, entry in defs)
        v = _VIAS.search(text, 0, m.start())
        end = _END_VIAS.search(text, v.end(), m.start()) if v is not None else None
        if v is not None and end is not None:  # bump the count, add the entries before END VIAS
            edits.append((v.start(2), len(v.group(2)), str(int(v.group(2)) + len(defs))))
            edits.append((end.start(), 0, body))
        else:  # a VIAS section of its own, before COMPONENTS (or NETS)
            c = _COMPONENTS.search(text, 0, m.start())
            edits.append((c.start() if c is not None else m.start(), 0, f"VIAS {len(defs)} ;\n{body}END VIAS\n\n"))
    out = []
    last = 0
    for at, length, piece in sorted(edits):
        out.append(text[last:at])
        out.append(piece)
        last = at + length
    out.append(text[last:])
    return "".join(out)


def write_routed_def(result: RoutingResult, path: str | os.PathLike[str]) -> Path:
    """Write the routed DEF of an imported design (atomically); read it with the input LEFs."""
    return atomic_write(path, routed_def_text(result).encode("utf-8", "surrogateescape"))
