"""Minimum area (LEF `AREA`): a routed net's copper on a layer that has a minimum area is
grown, where a piece of it is too small, by a stub of wire on the grid.

The pieces that fall short are the via stacks (a via from below and one above at the same
node: the layer holds only the two via pads) and short jogs between two vias. For each
such piece, a straight stub of grid nodes is run out of one of its nodes, along the
layer's preferred direction first, then the other ways, or through one of its nodes reaching
both ways, then along the 45-degree axes, over nodes and moves the net may use (the
router's grid, with the net's own pins released), until the piece reaches the area. The stub is one more path of the net: the router commits it, stamps its halo and
writes it like any wire, so it keeps every spacing rule by construction. A piece that no
stub can grow is returned as short: the router then routes the net again without the vias
that made it (`short_vias`), and keeps the tree with the fewest short pieces.

Areas are reckoned as the DEF draws the copper (wire segments with flat ends, via metal
rectangles): the smaller reading, since the GDS ends a wire with half its width more.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import shapely
from shapely.geometry import LineString, box

from .grid import DIRS
from .pins import MIN_AREA_MARGIN, PinSite, site_copper
from .tech import merge, shifted

if TYPE_CHECKING:
    from .router import Router

MAX_STUB = 64  # nodes: the longest stub tried
SQRT2 = math.sqrt(2.0)


def wire_pieces(xs: np.ndarray, ys: np.ndarray, w: float):
    """The copper that the routed GDS draws (and the DEF, read by KLayout) for a wire of
    width `w` through the points (xs, ys) (each step horizontal, vertical or at 45 degrees):
    each step on its own, a horizontal or vertical one a rectangle ending flat at its
    points, a 45-degree one the hull of the octagons around its two points, with the half
    width and the octagon's corners rounded up to the nanometre as `outputs.gds.wire_piece`
    rounds them; a step is straight, or nothing, as its ends round to the nanometre (the
    writers' `to_dbu`). The points themselves are kept as they are (the writers round them
    to the nanometre: for points on it, the same copper), in the frame of the via pads and
    pins they are merged with. No outer corner square at a 90-degree bend, no half width
    beyond an end."""
    xs, ys = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
    px, py = np.round(xs / 0.001), np.round(ys / 0.001)  # nm, as `outputs.gds.to_dbu`
    wn = round(w / 0.001)
    h = math.ceil(wn / 2.0) * 0.001  # the half width rounded up (an odd width's path reaches no further)
    c = math.ceil(wn / 2.0 * (SQRT2 - 1.0) - 1e-9) * 0.001  # the octagon's corner offset, as `wire_piece`
    x0, y0, x1, y1 = xs[:-1], ys[:-1], xs[1:], ys[1:]
    vertical, horizontal = px[1:] == px[:-1], py[1:] == py[:-1]
    keep = ~(vertical & horizontal)
    s = np.flatnonzero(keep & (vertical | horizontal))
    ex, ey = h * vertical[s], h * ~vertical[s]  # half widths across each straight step
    parts = list(shapely.box(np.minimum(x0[s], x1[s]) - ex, np.minimum(y0[s], y1[s]) - ey,
                             np.maximum(x0[s], x1[s]) + ex, np.maximum(y0[s], y1[s]) + ey))
    d = np.flatnonzero(keep & ~(vertical | horizontal))
    if len(d):
        octagon = np.array([(h, c), (c, h), (-c, h), (-h, c), (-h, -c), (-c, -h), (c, -h), (h, -c)])
        ends = np.stack([np.stack([x0[d], y0[d]], axis=-1), np.stack([x1[d], y1[d]], axis=-1)], axis=1)  # (n, 2, 2)
        pts = (ends[:, :, None, :] + octagon[None, None, :, :]).reshape(len(d), -1, 2)
        parts += list(shapely.convex_hull(shapely.multipoints(pts)))
    return shapely.union_all(parts) if parts else shapely.Polygon()


def run_copper(router: "Router", path: np.ndarray, run: np.ndarray, layer: int, cap: str = "flat"):
    """The copper of the nodes path[run] (consecutive, on `layer`): the wire through them
    and the via metal where the path changes layer at one of them; None if neither. `cap`:
    "pieces", the wire exactly as the GDS and DEF draw it (`wire_pieces`); "flat", the
    polyline with flat ends and mitred bends (the outer corner square of a 90-degree bend
    more); "square", ends half a width further, which holds the octagon ends of 45-degree
    pieces."""
    tech, g = router.tech, router.grid
    w = tech.layers[layer].width
    rc = path[run]
    xs, ys = g.xy(rc[:, 1], rc[:, 2])
    parts = []
    if len(rc) >= 2:
        if cap == "pieces":
            parts.append(wire_pieces(np.asarray(xs, dtype=float), np.asarray(ys, dtype=float), w))
        else:
            parts.append(LineString(np.column_stack([xs, ys])).buffer(w / 2.0, cap_style=cap, join_style="mitre"))
    # the path leaves the layer only before the run's first node and after its last (the
    # nodes between are the run's own): a via pad there, first before last
    for k, nb in ((0, int(run[0]) - 1), (len(run) - 1, int(run[-1]) + 1)):
        if 0 <= nb < len(path) and path[nb, 0] != layer:
            lo = min(layer, int(path[nb, 0]))
            rect = tech.via(lo, router.via_alt.get((lo, int(rc[k, 1]), int(rc[k, 2])), 0)).metal(layer)
            parts.append(box(*shifted(rect, float(xs[k]), float(ys[k]))))
    return shapely.union_all(parts) if parts else None


def path_vias(path: np.ndarray) -> list[tuple[int, int, int]]:
    """(lower layer, row, col) of each via along a grid path (where it changes layer)."""
    k = np.flatnonzero(path[1:, 0] != path[:-1, 0])
    lo = np.minimum(path[k, 0], path[k + 1, 0])
    return [(int(a), int(b), int(c)) for a, b, c in zip(lo, path[k, 1], path[k, 2])]


def _pad_reach(router: "Router", layer: int) -> float:
    """How far the metal of a via on `layer` reaches from the via centre, at most."""
    return max((max(abs(v) for v in via.metal(layer)) for _, via in router.tech.vias_on(layer)), default=0.0)


def _straight_length(rc: np.ndarray, pitch: float) -> float:
    """The length (um) of the longest straight stretch of the planar moves along rc."""
    if len(rc) < 2:
        return 0.0
    d = np.diff(rc[:, 1:], axis=0)
    code = (d[:, 0] + 1) * 3 + (d[:, 1] + 1)
    ends = np.flatnonzero(np.diff(code) != 0)
    bounds = np.concatenate([[-1], ends, [len(code) - 1]])
    lengths = np.diff(bounds)
    starts = bounds[:-1] + 1
    diag = (d[starts, 0] != 0) & (d[starts, 1] != 0)
    return float((lengths * np.where(diag, SQRT2, 1.0)).max() * pitch)


def _pieces(router: "Router", sites: list["PinSite"], paths: list[np.ndarray], layer: int, need: float):
    """(polygon, node cells on `layer`) of each connected piece of the net's copper on
    `layer` that may hold less than `need` um^2. Copper that alone holds `need` (a pin's
    shape, or a wire run whose longest straight stretch does: a rectangle of the layer's
    width) is big: a piece that touches it is big enough, so only the rest is merged into
    pieces, and a piece is kept when it touches no big copper (the big copper's geometry
    is built only where a piece's bounds meet it)."""
    w = router.tech.layers[layer].width
    geoms, cells = [], []
    big: list[tuple[tuple[float, float, float, float], object]] = []  # (bounds, geometry or (path, run))
    for site in sites:  # pin copper on this layer joins the pieces it touches
        for gm, centreline, lay in site_copper(router.design, site):
            if lay == layer:
                gm = gm.buffer(w / 2.0, cap_style="flat") if centreline else gm
                if gm.area >= need:
                    big.append((gm.bounds, gm))
                else:
                    geoms.append(gm)
                    cells.append(np.zeros((0, 3), dtype=np.int64))
    # beyond a run's nodes: its wire with mitred bends (shapely's mitre limit, 5 half-widths)
    # and its via pads
    reach = 2.5 * w + _pad_reach(router, layer)
    for path in paths:
        on = np.flatnonzero(path[:, 0] == layer)
        if not len(on):
            continue
        splits = np.flatnonzero(np.diff(on) != 1) + 1
        for run in np.split(on, splits):
            rc = path[run]
            if _straight_length(rc, router.grid.pitch) * w >= need:
                xs, ys = router.grid.xy(rc[:, 1], rc[:, 2])
                big.append(((xs.min() - reach, ys.min() - reach, xs.max() + reach, ys.max() + reach), (path, run)))
                continue
            copper = run_copper(router, path, run, layer)
            if copper is not None:
                geoms.append(copper)
                cells.append(rc)
    if not geoms:
        return []
    merged = merge(geoms)
    parts = list(merged.geoms) if hasattr(merged, "geoms") else [merged]
    out = []
    tree = shapely.STRtree(geoms)
    for part in parts:
        x0, y0, x1, y1 = part.bounds
        touches = False
        for k, (bb, gm) in enumerate(big):
            if bb[0] > x1 or bb[2] < x0 or bb[1] > y1 or bb[3] < y0:
                continue
            if isinstance(gm, tuple):  # built on first need
                gm = run_copper(router, gm[0], gm[1], layer)
                big[k] = (bb, gm)
            if gm is not None and part.intersects(gm):
                touches = True
                break
        if touches:
            continue
        hit = tree.query(part, predicate="intersects")
        own = [cells[k] for k in hit if len(cells[k])]
        out.append((part, np.concatenate(own) if own else np.zeros((0, 3), dtype=np.int64)))
    return out


def min_area_stubs(router: "Router", sites: list["PinSite"],
                   paths: list[np.ndarray]) -> tuple[list[np.ndarray], list[tuple[int, np.ndarray]]]:
    """(stubs, short): the stubs (grid paths) that bring the pieces of a net's copper up to
    their layer's minimum area where the grid leaves room, and (layer, node cells) of each
    piece no stub could grow. Call with the net's pins released on the router's grid."""
    tech = router.tech
    layers = {int(lay) for p in paths for lay in np.unique(p[:, 0])}
    need = [lay for lay in sorted(layers) if tech.layers[lay].min_area]
    if not need or not any(len(np.unique(p[:, 0])) > 1 for p in paths):
        return [], []  # no via: every piece touches a pin or is a wire of its own length
    stubs: list[np.ndarray] = []
    short: list[tuple[int, np.ndarray]] = []
    for lay in need:
        lt = tech.layers[lay]
        area = lt.min_area * MIN_AREA_MARGIN
        step_area = lt.width * router.grid.pitch
        for part, cells in _pieces(router, sites, paths + stubs, lay, area):
            if part.area >= area or not len(cells):
                continue
            k = int(np.ceil((area - part.area) / step_area))
            grown = False
            while k <= MAX_STUB:  # the stub overlaps the via pads: lengthen it until the piece is big enough
                stub = _stub(router, cells, lay, k)
                if stub is None:
                    break
                xs, ys = router.grid.xy(stub[:, 1], stub[:, 2])
                wire = LineString(np.column_stack([xs, ys])).buffer(lt.width / 2.0, cap_style="flat")
                if part.union(wire).area >= area:
                    stubs.append(stub)
                    grown = True
                    break
                k += 1
            if not grown:
                short.append((lay, cells))
    return stubs, short


def short_vias(paths: list[np.ndarray], short: list[tuple[int, np.ndarray]]) -> np.ndarray:
    """(lower layer, row, col) of the vias that make the short pieces: at each node of a
    piece where the paths change layer, the via above the piece's layer if they take one
    there, else the via below. Forbidding them makes the next tree leave the piece's layer
    elsewhere, or run along it for longer."""
    vias = set()
    for path in paths:
        ks = np.flatnonzero(path[1:, 0] != path[:-1, 0])
        for k in ks.tolist():
            j = int(min(path[k, 0], path[k + 1, 0]))
            vias.add((j, int(path[k, 1]), int(path[k, 2])))
    out = set()
    for lay, cells in short:
        for r, c in {(int(a), int(b)) for a, b in cells[:, 1:]}:
            if (lay, r, c) in vias:
                out.add((lay, r, c))
            elif (lay - 1, r, c) in vias:
                out.add((lay - 1, r, c))
    return np.array(sorted(out), dtype=np.int64).reshape(-1, 3)


def _stub(router: "Router", cells: np.ndarray, lay: int, k: int) -> np.ndarray | None:
    """A straight run of k moves on free nodes and allowed moves that holds one of `cells`:
    first out of a cell (along the layer's preferred direction first, then across it), then
    through a cell, reaching both ways (the preferred axis first), then the same along the
    45-degree axes. None if there is none."""
    direction = router.tech.layers[lay].direction
    order = [0, 4, 2, 6] if direction != "vertical" else [2, 6, 0, 4]  # planar moves: E, W / N, S
    nodes = sorted({(int(a), int(b)) for a, b in cells[:, 1:]})
    for moves in (order, [1, 5, 3, 7]):
        for move in moves:  # out of a cell
            for r, c in nodes:
                run = _run(router, lay, r, c, move, k, True)
                if run is not None:
                    return run
        for move in moves[::2]:  # through a cell: `back` moves behind it, k - back ahead
            for back in range(1, k):
                for r, c in nodes:
                    dr, dc = int(DIRS[move, 0]), int(DIRS[move, 1])
                    run = _run(router, lay, r - back * dr, c - back * dc, move, k, False)
                    if run is not None:
                        return run
    return None


def _run(router: "Router", lay: int, r: int, c: int, move: int, k: int, own: bool) -> np.ndarray | None:
    """The k moves along `move` from (lay, r, c), if every node is free and every move
    allowed (the first node too, unless it is `own`, a node of the net's copper)."""
    blocked, forbidden = router.searcher.blocked, router.searcher.forbidden
    _, R, C = router.shape
    dr, dc = int(DIRS[move, 0]), int(DIRS[move, 1])
    if not (0 <= r < R and 0 <= c < C) or (not own and blocked[lay, r, c]):
        return None
    run = [(lay, r, c)]
    for _ in range(k):
        _, r0, c0 = run[-1]
        r1, c1 = r0 + dr, c0 + dc
        if not (0 <= r1 < R and 0 <= c1 < C) or blocked[lay, r1, c1] or (int(forbidden[lay, r0, c0]) >> move) & 1:
            return None
        run.append((lay, r1, c1))
    return np.array(run, dtype=np.int64)
