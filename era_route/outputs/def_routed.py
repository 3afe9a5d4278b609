"""The routed DEF of an imported design: the input DEF, byte for byte, plus the wiring.

`routed_def_text(result)` copies the DEF text `load_def` read and adds, inside the NETS
section, to the entry of every routed net (before its closing ``;``):

    + ROUTED <layer> ( x y ) ( x y ) ...          the first wire
      NEW <layer> ( x y ) ( x y ) ...             each further wire (pin stubs included)
      NEW <lower layer> ( x y ) <LEF via name>    each via

Coordinates are in the input's DEF units (nodes lie on the DEF grid, so they are exact);
the points of a wire are its corners, consecutive points differ by a horizontal, vertical
or 45-degree step (a pin stub from the edge of a pin too small for a node may be at
another angle; KLayout reads it as written). The vias are the LEF VIA definitions the
importer chose (their metal lies inside the via square the router used). Wires take the
layer's LEF default WIDTH (which may be narrower than the one model width, never wider:
the model uses the maximum over the routed layers). Nothing else of the input changes:
failed nets, special nets and nets that already had wiring keep their entries as written.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from ..result import RoutingResult
from .atomic import atomic_write
from .def_lef import points_text

__all__ = ["routed_def_text", "write_routed_def"]

_SECTION = re.compile(r"^[ \t]*NETS[ \t]+\d+[ \t]*;", re.MULTILINE)
_END = re.compile(r"^[ \t]*END[ \t]+NETS\b", re.MULTILINE)
_TOKEN = re.compile(r'"[^"]*"|;|[^\s;]+')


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


def _wiring(result: RoutingResult, nr, units: int, via_names: tuple[str, ...]) -> list[str]:
    def u(v: float) -> int:
        return int(round(v * units))

    design = result.design
    pieces: list[str] = []
    for wire in nr.wires:
        text, n = points_text(wire.points, u)  # flat ends (extension 0), as in every DEF we write
        if n >= 2:
            pieces.append(f"{wire.layer} {text}")
    for via in nr.vias:
        vd = design.vias[via.index]
        pieces.append(f"{vd.lower} ( {u(via.x)} {u(via.y)} ) {via_names[via.index]}")
    return pieces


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
    inserts: list[tuple[int, str]] = []
    for nr in result.nets:
        if nr.status != "routed":
            continue
        at = ends.get(nr.name)
        if at is None:
            raise ValueError(f"net {nr.name!r} has no entry in the input DEF's NETS section")
        pieces = _wiring(result, nr, src.units, src.via_names)
        if not pieces:
            continue
        lines = [f"  + ROUTED {pieces[0]}"] + [f"    NEW {p}" for p in pieces[1:]]
        inserts.append((at, "\n" + "\n".join(lines) + "\n  "))
    out = []
    last = 0
    for at, piece in sorted(inserts):
        out.append(text[last:at])
        out.append(piece)
        last = at
    out.append(text[last:])
    return "".join(out)


def write_routed_def(result: RoutingResult, path: str | os.PathLike[str]) -> Path:
    """Write the routed DEF of an imported design (atomically); read it with the input LEFs."""
    return atomic_write(path, routed_def_text(result).encode("utf-8", "surrogateescape"))
