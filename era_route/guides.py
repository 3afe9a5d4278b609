"""Route guides in the ISPD 2018 contest format, as OpenROAD's global router writes them.

One block per net, coordinates in DEF database units::

    net123
    (
    x1 y1 x2 y2 Metal1
    ...
    )

`read_guides` gives {net name: [(layer index, x1, y1, x2, y2), ...]} for the nets of a
design (names matched as the DEF checker matches them: without DEF escapes, and through the
spelling era-route's DEF writer gives a name); `write_guides` writes such a dict, atomically
and deterministically (the design's net order, rectangles sorted); `route_guides` turns a
global route into guides; `guide_boxes` turns guides into node boxes of the routing grid
for the detailed router. Bad input raises `DesignError` naming the file and line.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .errors import DesignError
from .grid import GridGeometry
from .groute import GlobalRoute, merge_cells
from .lefdef import unescape
from .model import Design
from .outputs.atomic import atomic_write
from .outputs.def_lef import def_name

GuideRect = tuple[int, int, int, int, int]  # layer index, x1, y1, x2, y2 (DEF units)
DEFAULT_UNITS = 1000  # DEF units per um of era-route's own DEF writer


def def_units(design: Design) -> int:
    """DEF database units per um: the imported DEF's, else era-route's DEF writer's."""
    src = getattr(design, "imported", None)
    return int(src.units) if src is not None else DEFAULT_UNITS


def _net_keys(design: Design) -> dict[str, str]:
    keys: dict[str, str] = {}
    for net in design.nets:
        for k in (net.name, unescape(net.name), unescape(def_name(net.name))):
            keys.setdefault(k, net.name)
    return keys


def read_guides(path: str | os.PathLike, design: Design) -> dict[str, list[GuideRect]]:
    """The guides of `path` for `design`'s nets. Nets the imported DEF has but era-route
    does not route (power, single-pin, pre-routed: `design.imported.skipped_nets`) are
    skipped; any other unknown net or layer, a malformed line, a net given twice or a block
    left open is a `DesignError` naming `path:line`."""
    where = os.path.basename(os.fspath(path))
    try:
        with open(path, encoding="utf-8", errors="surrogateescape") as fh:
            lines = fh.read().splitlines()
    except FileNotFoundError:
        raise DesignError("--guide", f"guide file not found: {os.fspath(path)!r}") from None
    except OSError as exc:
        raise DesignError("--guide", f"cannot read guide file {os.fspath(path)!r}: {exc.strerror or exc}") from None
    keys = _net_keys(design)
    src = getattr(design, "imported", None)
    skipped = {unescape(n) for n in (src.skipped_nets if src is not None else ())}
    layers = {ly.name: i for i, ly in enumerate(design.layers)}
    out: dict[str, list[GuideRect]] = {}
    first_line: dict[str, int] = {}
    state, net, opened = "name", None, 0
    for no, raw in enumerate(lines, 1):
        text = raw.strip()
        if not text:
            continue
        at = f"{where}:{no}"
        if state == "name":
            parts = text.split()
            if len(parts) != 1 or parts[0] in "()":
                raise DesignError(at, f"expected a net name, got {text!r}")
            name = parts[0]
            net = keys.get(name, keys.get(unescape(name)))
            if net is None and unescape(name) not in skipped:
                raise DesignError(at, f"unknown net {name!r} (not a net of design {design.name!r})")
            if net is not None and net in first_line:
                raise DesignError(at, f"net {name!r} given twice (first at line {first_line[net]})")
            if net is not None:
                first_line[net] = no
                out[net] = []
            state = "open"
        elif state == "open":
            if text != "(":
                raise DesignError(at, f"expected '(' after the net name, got {text!r}")
            state, opened = "rects", no
        else:
            if text == ")":
                state = "name"
                continue
            parts = text.split()
            if len(parts) != 5:
                raise DesignError(at, f"expected 'x1 y1 x2 y2 LAYER' or ')', got {text!r}")
            try:
                x1, y1, x2, y2 = (int(v) for v in parts[:4])
            except ValueError:
                raise DesignError(at, f"coordinates must be integers (DEF units), got {text!r}") from None
            if not (x1 < x2 and y1 < y2):
                raise DesignError(at, f"rectangle {x1} {y1} {x2} {y2} is empty or inverted (need x1 < x2, y1 < y2)")
            lay = layers.get(parts[4])
            if lay is None:
                raise DesignError(at, f"unknown layer {parts[4]!r}; the design routes on "
                                      f"{', '.join(layers)}")
            if net is not None:
                out[net].append((lay, x1, y1, x2, y2))
    if state == "open":
        raise DesignError(f"{where}:{len(lines)}", "expected '(' after the last net name, got the end of the file")
    if state == "rects":
        raise DesignError(f"{where}:{len(lines)}", f"the block opened at line {opened} has no closing ')'")
    return out


def guides_text(design: Design, guides: dict[str, list[GuideRect]]) -> str:
    """The file `write_guides` writes."""
    known = {n.name for n in design.nets}
    bad = sorted(set(guides) - known)
    if bad:
        raise ValueError(f"guides: unknown net(s) {', '.join(map(repr, bad[:5]))}")
    L = len(design.layers)
    lines = []
    for net in design.nets:
        if net.name not in guides:
            continue
        lines += [def_name(net.name), "("]
        for lay, x1, y1, x2, y2 in sorted(set(tuple(int(v) for v in r) for r in guides[net.name])):
            if not 0 <= lay < L:
                raise ValueError(f"guides[{net.name!r}]: layer index {lay} outside 0..{L - 1}")
            lines.append(f"{x1} {y1} {x2} {y2} {design.layers[lay].name}")
        lines.append(")")
    return "\n".join(lines) + "\n" if lines else ""


def write_guides(path: str | os.PathLike, design: Design, guides: dict[str, list[GuideRect]]) -> Path:
    """Write `guides` (net name -> rectangles in DEF units) to `path` in the ISPD 2018 format,
    atomically; nets in the design's order, each net's rectangles sorted."""
    return atomic_write(path, guides_text(design, guides))


def route_guides(route: GlobalRoute, design: Design) -> dict[str, list[GuideRect]]:
    """The global route as guides: each net's GCells, merged into rectangles per layer, in
    DEF units of the design (`def_units`)."""
    units = def_units(design)
    g = route.gcells
    xs = np.rint(g.x_lines * units).astype(np.int64)
    ys = np.rint(g.y_lines * units).astype(np.int64)
    out: dict[str, list[GuideRect]] = {}
    for i, name in enumerate(route.names):
        rects = [(lay, int(xs[j0]), int(ys[i0]), int(xs[j1 + 1]), int(ys[i1 + 1]))
                 for lay, i0, j0, i1, j1 in merge_cells(route.cells(i))]
        out[name] = sorted(rects)
    return out


def guide_boxes(design: Design, grid: GridGeometry, rects: list[GuideRect],
                margin: int = 0) -> list[tuple[int, int, int, int, int]]:
    """Node boxes (layer, r0, c0, r1, c1), rows r0..r1-1 and cols c0..c1-1, of the nodes
    inside each guide rectangle grown by `margin` nodes (clipped to the grid; empty boxes
    left out)."""
    units = def_units(design)
    out = []
    for lay, x1, y1, x2, y2 in rects:
        r0, r1, c0, c1 = grid.index_window(x1 / units, y1 / units, x2 / units, y2 / units)
        r0, c0 = max(r0 - margin, 0), max(c0 - margin, 0)
        r1, c1 = min(r1 + margin, grid.rows), min(c1 + margin, grid.cols)
        if r1 > r0 and c1 > c0:
            out.append((int(lay), r0, c0, r1, c1))
    return out
