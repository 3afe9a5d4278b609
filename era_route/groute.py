"""The global route: every net on a coarse grid of GCells, negotiating congestion.

Three steps, each usable alone (docs/algorithm.md, "Global route"):

* `GCellGrid`: the die cut into GCells by vertical lines `x_lines` and horizontal lines
  `y_lines` (um); a routing-grid node belongs to the GCell its centre lies in. Made
  uniform (`uniform_gcells`, default `DEFAULT_TRACKS` tracks a side), from a DEF
  GCELLGRID (`def_gcells`), or from a guide file's rectangles (`guide_gcells`).
* `capacities`: per layer, the tracks that cross each GCell boundary, counted on the
  blocked-node array of the routing grid: a crossing is a pair of free nodes on either side
  of the boundary whose orthogonal move between them is allowed, and a track is one
  crossing in `tracks[l]` (the layer's wire pitch, w + s, in nodes): the count on the best
  of the `tracks[l]` track lattices. A layer whose `directions` is "horizontal" or
  "vertical" (Manhattan wiring) has no edges across its preferred direction; with
  `directions="preferred"` every layer with a preferred direction is treated so. Vias
  are unlimited unless `via_capacity` is set (then: via sites on the same kind of lattice).
* `global_route`: each net a tree on the 3-D GCell graph (4 planar neighbours and the
  vias), grown from its first pin to the nearest unconnected pin by a weighted A*
  (`era_route.gkernels`) until every pin is on it; then PathFinder negotiation: the cost
  of an edge is (base + history) * (1 + present * overflow-if-used), the nets over
  overflowed edges are ripped up and rerouted one at a time, history grows on the
  overflowed edges and the present factor grows each round, for at most `max_iterations`
  rounds; the least-overflow round is kept. Deterministic: fixed net order, integer edge
  costs, ties by node index.

What the detailed router takes from the result (`GlobalRoute`): `corridor(i, margin)`,
node boxes (layer, r0, c0, r1, c1) of net i's GCells grown by `margin` nodes;
`corridor_mask`; `order_hint`; and `era_route.guides.route_guides` for the ISPD 2018
guide file.

GCell graph numbering: `era_route.gkernels`.
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from . import gkernels as gk
from .grid import DOWN, UP, GridGeometry
from .model import Design
from .tech import Tech

DEFAULT_TRACKS = 15  # GCell side in wire pitches when nothing else gives it
SCALE = 1000  # integer cost units per GCell of planar wire
UNLIMITED = 1 << 30  # capacity of an edge that has no limit (vias by default)
DIRECTIONS = ("design", "preferred")


# --------------------------------------------------------------------------- GCell grid


@dataclass(frozen=True, eq=False)
class GCellGrid:
    """GCells over a routing grid. GCell (i, j) spans x_lines[j]..x_lines[j+1] and
    y_lines[i]..y_lines[i+1] (um) and holds the nodes of rows row_start[i]..row_start[i+1]-1
    and cols col_start[j]..col_start[j+1]-1 (every GCell holds at least one node)."""

    grid: GridGeometry
    x_lines: np.ndarray
    y_lines: np.ndarray
    col_start: np.ndarray
    row_start: np.ndarray
    col_of: np.ndarray  # (cols,) GCell column of each node column
    row_of: np.ndarray  # (rows,)

    @property
    def shape(self) -> tuple[int, int, int]:
        """(layers, GCell rows, GCell cols)."""
        return (self.grid.layers, len(self.row_start) - 1, len(self.col_start) - 1)

    def flat(self, nodes: np.ndarray) -> np.ndarray:
        """Flat GCell-graph indices of routing-grid nodes, an (n, 3) (layer, row, col) array."""
        nodes = np.asarray(nodes, dtype=np.int64).reshape(-1, 3)
        _, R, C = self.shape
        return (nodes[:, 0] * R + self.row_of[nodes[:, 1]]) * C + self.col_of[nodes[:, 2]]


def gcells_from_lines(grid: GridGeometry, x_lines: Sequence[float], y_lines: Sequence[float]) -> GCellGrid:
    """A GCell grid with the given boundary lines (um, increasing); lines outside the node
    range are dropped, and the outer lines are taken as they are. Raises ValueError (naming
    x_lines / y_lines) when a GCell would hold no node."""
    out = {}
    for axis, lines, n, o in (("x_lines", x_lines, grid.cols, grid.origin[0]),
                              ("y_lines", y_lines, grid.rows, grid.origin[1])):
        a = np.asarray(lines, dtype=np.float64)
        if a.ndim != 1 or len(a) < 2 or not np.all(np.isfinite(a)) or np.any(np.diff(a) <= 0):
            raise ValueError(f"{axis}: expected at least 2 increasing finite numbers")
        pos = o + np.arange(n) * grid.pitch
        cell = np.clip(np.searchsorted(a, pos + 1e-9, side="right") - 1, 0, len(a) - 2)
        start = np.searchsorted(cell, np.arange(len(a) - 1), side="left")
        start = np.append(start, n).astype(np.int64)
        if np.any(np.diff(start) <= 0):
            k = int(np.nonzero(np.diff(start) <= 0)[0][0])
            raise ValueError(f"{axis}: GCell {k} ({a[k]:g} .. {a[k + 1]:g} um) holds no grid node "
                             f"(pitch {grid.pitch:g} um): make the GCells larger")
        out[axis] = (a, start, cell.astype(np.int64))
    (xa, cs, co), (ya, rs, ro) = out["x_lines"], out["y_lines"]
    return GCellGrid(grid, xa, ya, cs, rs, co, ro)


def _lines(lo: float, hi: float, first: float, step: float) -> list[float]:
    """lo, then first + k * step strictly inside (lo, hi), then hi."""
    inner = []
    k = math.ceil((lo - first) / step - 1e-9)
    while True:
        v = first + k * step
        if v >= hi - 1e-9:
            break
        if v > lo + 1e-9:
            inner.append(v)
        k += 1
    return [lo, *inner, hi]


def track_nodes(tech: Tech, pitch: float) -> tuple[int, ...]:
    """Per layer, its wire pitch (width + spacing) in grid nodes, rounded up (at least 1)."""
    return tuple(max(1, math.ceil(tech.centre_to_centre(l) / pitch - 1e-9)) for l in range(len(tech.layers)))


def uniform_gcells(design: Design, grid: GridGeometry, size: int | None = None, *,
                   tracks: int = DEFAULT_TRACKS) -> GCellGrid:
    """Square GCells of `size` nodes a side (default: `tracks` times the commonest wire
    pitch of the layers, in nodes), boundaries half-way between nodes, clipped to the die."""
    if size is None:
        t = track_nodes(Tech.of(design), grid.pitch)
        common = max(sorted(set(t)), key=t.count)
        size = tracks * common
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 1:
        raise ValueError(f"size: expected an int >= 1 (nodes per GCell side), got {size!r}")
    x0, y0, x1, y1 = design.die
    ox, oy = grid.origin
    p = grid.pitch
    return gcells_from_lines(grid, _holding_nodes(_lines(x0, x1, ox + (size - 0.5) * p, size * p), ox, p, grid.cols),
                             _holding_nodes(_lines(y0, y1, oy + (size - 0.5) * p, size * p), oy, p, grid.rows))


_GCELLGRID = re.compile(r"\bGCELLGRID\s+([XYxy])\s+(-?\d+(?:\.\d*)?)\s+DO\s+(\d+)\s+STEP\s+(\d+(?:\.\d*)?)\s*;")


def def_gcells(design: Design, grid: GridGeometry) -> GCellGrid | None:
    """The GCells of the DEF GCELLGRID statements of an imported design (None if it has none).
    The lines of every statement on an axis are merged; the die edges close the grid."""
    src = getattr(design, "imported", None)
    if src is None:
        return None
    found: dict[str, list[float]] = {"X": [], "Y": []}
    for axis, start, count, step in _GCELLGRID.findall(src.text):
        s, n, st = float(start), int(count), float(step)
        found[axis.upper()] += [(s + k * st) / src.units for k in range(n)]
    if not found["X"] or not found["Y"]:
        return None
    x0, y0, x1, y1 = design.die
    xs = sorted({x for x in found["X"] if x0 + 1e-9 < x < x1 - 1e-9})
    ys = sorted({y for y in found["Y"] if y0 + 1e-9 < y < y1 - 1e-9})
    return gcells_from_lines(grid, _holding_nodes([x0, *xs, x1], grid.origin[0], grid.pitch, grid.cols),
                             _holding_nodes([y0, *ys, y1], grid.origin[1], grid.pitch, grid.rows))


def _holding_nodes(lines: list[float], first: float, pitch: float, n: int) -> list[float]:
    """`lines` without the inner lines that would leave a GCell with no node (a DEF
    GCELLGRID, or a uniform grid whose nodes start half a pitch or more inside the die, can
    begin with a sliver narrower than the node pitch): such a cell is merged into its
    neighbour."""
    pos = first + np.arange(n) * pitch + 1e-9

    def holds(a: float, b: float) -> bool:
        return bool(np.any((pos >= a) & (pos < b)))

    kept = [lines[0]]
    for v in lines[1:-1]:
        if holds(kept[-1], v):
            kept.append(v)
    while len(kept) > 1 and not holds(kept[-1], lines[-1] + 1e-6):
        kept.pop()  # the last cell, up to the far edge, holds no node: merge it backwards
    return kept + [lines[-1]]


def guide_gcells(design: Design, grid: GridGeometry, guides: dict, units: int) -> GCellGrid:
    """The uniform GCell grid a guide file's rectangles (DEF units) lie on: the step is the
    gcd of the coordinates' offsets from the die's lower-left corner (coordinates on the die
    edge left out, as the last GCell may be clipped there)."""
    x0, y0, x1, y1 = (round(v * units) for v in design.die)
    gx = gy = 0
    for rects in guides.values():
        for _, a, b, c, d in rects:
            for v in (a, c):
                if v not in (x0, x1):
                    gx = math.gcd(gx, v - x0)
            for v in (b, d):
                if v not in (y0, y1):
                    gy = math.gcd(gy, v - y0)
    if gx == 0 or gy == 0:
        raise ValueError("guides: no rectangle edge inside the die to take the GCell size from")
    die = design.die
    return gcells_from_lines(grid, _holding_nodes(_lines(die[0], die[2], die[0] + gx / units, gx / units),
                                                  grid.origin[0], grid.pitch, grid.cols),
                             _holding_nodes(_lines(die[1], die[3], die[1] + gy / units, gy / units),
                                            grid.origin[1], grid.pitch, grid.rows))


def default_gcells(design: Design, grid: GridGeometry, *, tracks: int = DEFAULT_TRACKS) -> GCellGrid:
    """The DEF's GCELLGRID if it has one, else `uniform_gcells`."""
    return def_gcells(design, grid) or uniform_gcells(design, grid, tracks=tracks)


# --------------------------------------------------------------------------- capacities


@dataclass(frozen=True, eq=False)
class Capacity:
    """Edge capacities of the GCell graph, one per edge in the `gkernels` numbering."""

    gcells: GCellGrid
    cap: np.ndarray  # (E,) int64 tracks (vias: sites, or UNLIMITED)
    usable: np.ndarray  # (E,) bool: the edge may carry wire at all (direction rules, a via exists)
    tracks: tuple[int, ...]

    @property
    def offsets(self) -> tuple[int, int, int]:
        """(first east-west, first north-south, first via) edge index."""
        L, R, C = self.gcells.shape
        ov = L * R * (C - 1)
        return 0, ov, ov + L * (R - 1) * C

    def views(self, a: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per-edge array `a` (default: cap) as (east-west (L, R, C-1), north-south
        (L, R-1, C), via (L-1, R, C)) views."""
        a = self.cap if a is None else a
        L, R, C = self.gcells.shape
        _, ov, ou = self.offsets
        return (a[:ov].reshape(L, R, C - 1), a[ov:ou].reshape(L, R - 1, C), a[ou:].reshape(L - 1, R, C))


def _lattice_count(ok: np.ndarray, starts: np.ndarray, t: int) -> np.ndarray:
    """Per group of rows (axis 0, groups starting at `starts`), the most True entries on one
    lattice r = p (mod t), p = 0..t-1: the free tracks of a boundary."""
    r = np.arange(ok.shape[0])
    best = None
    for p in range(t):
        sel = (r % t == p)
        cnt = np.add.reduceat(ok & sel.reshape((-1,) + (1,) * (ok.ndim - 1)), starts, axis=0)
        best = cnt if best is None else np.maximum(best, cnt)
    return best.astype(np.int64)


def capacities(gcells: GCellGrid, blocked: np.ndarray, forbidden: np.ndarray | None, tech: Tech, *,
               directions: str = "design", via_capacity: bool = False) -> Capacity:
    """Edge capacities from the routing grid's blocked nodes and forbidden moves (the
    rasterised design, before any net is routed). See the module docstring."""
    if directions not in DIRECTIONS:
        raise ValueError(f"directions must be one of {', '.join(DIRECTIONS)}, got {directions!r}")
    L, R, C = gcells.shape
    if blocked.shape != gcells.grid.shape:
        raise ValueError(f"blocked: shape {blocked.shape} is not the grid's {gcells.grid.shape}")
    if forbidden is not None and forbidden.shape != blocked.shape:
        raise ValueError(f"forbidden: shape {forbidden.shape} is not the grid's {blocked.shape}")
    if len(tech.layers) != L:
        raise ValueError(f"tech: {len(tech.layers)} layers, the grid has {L}")
    tracks = track_nodes(tech, gcells.grid.pitch)
    free = ~blocked

    def allowed(lay, ix, k):
        if forbidden is None:
            return True
        return ((forbidden[lay][ix] >> k) & 1) == 0

    ew = np.zeros((L, R, max(C - 1, 0)), np.int64)
    ns = np.zeros((L, max(R - 1, 0), C), np.int64)
    ew_ok = np.ones(L, bool)
    ns_ok = np.ones(L, bool)
    b_cols = gcells.col_start[1:-1]
    b_rows = gcells.row_start[1:-1]
    for lay in range(L):
        ly = tech.layers[lay]
        rule = ly.directions
        if directions == "preferred" and ly.direction is not None:
            rule = ly.direction
        ew_ok[lay] = rule != "vertical"
        ns_ok[lay] = rule != "horizontal"
        t = tracks[lay]
        if C > 1 and ew_ok[lay]:
            a, b = (slice(None), b_cols - 1), (slice(None), b_cols)
            cross = free[lay][a] & free[lay][b] & allowed(lay, a, 0) & allowed(lay, b, 4)
            ew[lay] = _lattice_count(cross, gcells.row_start[:-1], t)
        if R > 1 and ns_ok[lay]:
            a, b = (b_rows - 1, slice(None)), (b_rows, slice(None))
            cross = free[lay][a] & free[lay][b] & allowed(lay, a, 2) & allowed(lay, b, 6)
            ns[lay] = _lattice_count(cross.T, gcells.col_start[:-1], t).T
    via = np.full((max(L - 1, 0), R, C), UNLIMITED, np.int64)
    via_ok = np.array([tech.via(j) is not None for j in range(L - 1)], bool)
    if via_capacity:
        for j in range(L - 1):
            ok = free[j] & free[j + 1] & allowed(j, (), UP) & allowed(j + 1, (), DOWN)
            t = max(tracks[j], tracks[j + 1])
            rr, cc = np.arange(ok.shape[0]) % t, np.arange(ok.shape[1]) % t
            best = None
            for pr in range(t):
                for pc in range(t):
                    sub = ok & (rr == pr)[:, None] & (cc == pc)[None, :]
                    cnt = np.add.reduceat(np.add.reduceat(sub.astype(np.int64), gcells.row_start[:-1], axis=0),
                                          gcells.col_start[:-1], axis=1)
                    best = cnt if best is None else np.maximum(best, cnt)
            via[j] = best
    cap = np.concatenate([ew.ravel(), ns.ravel(), via.ravel()])
    usable = np.concatenate([np.repeat(ew_ok, ew[0].size), np.repeat(ns_ok, ns[0].size),
                             np.repeat(via_ok, R * C)])
    return Capacity(gcells, cap, usable, tracks)


# --------------------------------------------------------------------------- the route


@dataclass
class GRouteStats:
    """Totals of a global route (times are wall clock, in seconds)."""

    overflow: int = 0  # sum over edges of max(0, usage - capacity)
    max_overflow: int = 0
    overflowed_edges: int = 0
    wirelength: int = 0  # planar GCell edges used, over all nets
    vias: int = 0
    iterations: int = 0  # negotiation rounds after the first pass
    rerouted: int = 0  # net reroutes over all rounds
    expanded: int = 0  # GCell-graph nodes expanded by every search
    time_s: float = 0.0
    history: list[int] = field(default_factory=list)  # total overflow after each round (first pass first)


@dataclass(eq=False)
class GlobalRoute:
    """The result: per net (in the order given), its tree's GCell nodes and edges (flat
    indices, sorted), and the shared usage."""

    capacity: Capacity
    names: list[str]
    pins: list[list[np.ndarray]]  # per net, per pin: its flat GCell nodes
    nodes: list[np.ndarray]
    edges: list[np.ndarray]
    usage: np.ndarray
    failed: list[int]  # nets with a pin no usable edge reaches (their tree is partial)
    stats: GRouteStats

    @property
    def gcells(self) -> GCellGrid:
        return self.capacity.gcells

    def cells(self, i: int) -> np.ndarray:
        """(n, 3) (layer, GCell row, GCell col) of net i's tree."""
        L, R, C = self.gcells.shape
        n = self.nodes[i]
        return np.stack([n // (R * C), (n // C) % R, n % C], axis=1)

    def overflow(self) -> np.ndarray:
        """Per edge, max(0, usage - capacity)."""
        return np.maximum(self.usage - self.capacity.cap, 0)

    def corridor(self, i: int, margin: int = 0) -> list[tuple[int, int, int, int, int]]:
        """Node boxes (layer, r0, c0, r1, c1), rows r0..r1-1 and cols c0..c1-1 of the routing
        grid, covering net i's GCells grown by `margin` nodes on every side (clipped)."""
        g = self.gcells
        _, R, C = g.grid.shape
        out = []
        for lay, i0, j0, i1, j1 in merge_cells(self.cells(i)):
            out.append((lay, max(int(g.row_start[i0]) - margin, 0), max(int(g.col_start[j0]) - margin, 0),
                        min(int(g.row_start[i1 + 1]) + margin, R), min(int(g.col_start[j1 + 1]) + margin, C)))
        return out

    def corridor_mask(self, i: int, margin: int = 0, out: np.ndarray | None = None) -> np.ndarray:
        """Bool (layers, rows, cols) mask of `corridor(i, margin)` (written into `out`, which
        is cleared first, when given)."""
        mask = np.zeros(self.gcells.grid.shape, bool) if out is None else out
        mask[...] = False
        for lay, r0, c0, r1, c1 in self.corridor(i, margin):
            mask[lay, r0:r1, c0:c1] = True
        return mask

    def order_hint(self, by: str = "length") -> list[int]:
        """Net indices in a suggested detailed-routing order.

        "length": shortest global route first (planar GCells + vias), ties by name;
        "congestion": most congested first, by the highest usage / capacity over the net's
        planar edges, then longer first, then name."""
        _, ou = self.capacity.offsets[1:]
        length = [len(e) for e in self.edges]
        if by == "length":
            return sorted(range(len(self.names)), key=lambda i: (length[i], self.names[i]))
        if by == "congestion":
            cap = self.capacity.cap
            ratio = []
            for e in self.edges:
                e = e[e < ou]
                ratio.append(float(np.max(self.usage[e] / np.maximum(cap[e], 1))) if len(e) else 0.0)
            return sorted(range(len(self.names)), key=lambda i: (-ratio[i], -length[i], self.names[i]))
        raise ValueError(f"by must be 'length' or 'congestion', got {by!r}")


def merge_cells(cells: np.ndarray) -> list[tuple[int, int, int, int, int]]:
    """Cover a set of (layer, row, col) cells by rectangles (layer, r0, c0, r1, c1),
    inclusive: runs along each row, then equal runs of consecutive rows merged. Sorted."""
    cells = np.unique(np.asarray(cells, dtype=np.int64).reshape(-1, 3), axis=0)
    runs: dict[tuple[int, int, int], list[int]] = {}  # (layer, c0, c1) -> rows
    start = 0
    for k in range(1, len(cells) + 1):
        if k == len(cells) or cells[k, 0] != cells[k - 1, 0] or cells[k, 1] != cells[k - 1, 1] \
                or cells[k, 2] != cells[k - 1, 2] + 1:
            lay, r, c0 = (int(v) for v in cells[start])
            runs.setdefault((lay, c0, int(cells[k - 1, 2])), []).append(r)
            start = k
    out = []
    for (lay, c0, c1), rows in runs.items():
        r0 = prev = rows[0]
        for r in rows[1:] + [None]:
            if r is None or r != prev + 1:
                out.append((lay, r0, c0, prev, c1))
                r0 = r
            prev = r
    return sorted(out)


class _Negotiator:
    """The state of one global route: costs, usage, history, the nets' trees."""

    def __init__(self, capacity: Capacity, pins: list[list[np.ndarray]], via_cost: float,
                 present: float, history_step: float, window: int) -> None:
        self.capacity = capacity
        L, R, C = capacity.gcells.shape
        self.shape = (L, R, C)
        n = L * R * C
        _, _, ou = capacity.offsets
        self.base = np.ones(len(capacity.cap), np.float64)
        self.base[ou:] = via_cost
        self.hist = np.zeros(len(capacity.cap), np.float64)
        self.usage = np.zeros(len(capacity.cap), np.int64)
        self.present = present
        self.history_step = history_step
        self.window = window
        self.cost = np.empty(len(capacity.cap), np.int64)
        self.hp = np.int64(SCALE)
        self.hv = np.int64(round(SCALE * via_cost))  # no more than any via edge costs
        self._update(np.arange(len(capacity.cap)))
        self.pins = pins
        self.g = np.zeros(n, np.int64)
        self.pred = np.zeros(n, np.int64)
        self.mark = np.zeros(n, np.int32)
        self.tmark = np.zeros(n, np.int32)
        self.gen = 0
        self.intree = np.zeros(n, np.int64)  # == tgen: on the tree of the net being routed
        self.tgen = 0
        self.heap_k = np.zeros(7 * n + 8, np.int64)
        self.heap_n = np.zeros(7 * n + 8, np.int64)
        self.out = np.zeros(n, np.int64)
        self.tree = np.zeros(n, np.int64)
        self.ebuf = np.zeros(n, np.int64)
        self.expanded = 0

    def _update(self, e: np.ndarray) -> None:
        """Recompute the integer cost of edges e from base, history, usage and capacity."""
        cap = self.capacity.cap[e]
        over = np.maximum(self.usage[e] + 1 - cap, 0)
        c = SCALE * (self.base[e] + self.hist[e]) * (1.0 + self.present * over)
        c = np.minimum(np.rint(c), 1 << 50).astype(np.int64)
        self.cost[e] = np.where(self.capacity.usable[e], c, -1)

    def add(self, edges: np.ndarray, sign: int) -> None:
        if len(edges):
            self.usage[edges] += sign
            self._update(edges)

    def route(self, k: int) -> tuple[np.ndarray, np.ndarray, bool]:
        """(tree nodes, tree edges, complete) of net k on the current costs."""
        L, R, C = self.shape
        pins = [p for p in self.pins[k] if len(p)]
        if not pins:
            return np.zeros(0, np.int64), np.zeros(0, np.int64), True
        flat = np.concatenate(pins)
        ptr = np.zeros(len(pins) + 1, np.int64)
        ptr[1:] = np.cumsum([len(p) for p in pins])
        self.tgen += 1
        nt, ne, ok, exp, gen = gk.grow_tree(
            self.cost, L, R, C, flat, ptr, self.window, self.hp, self.hv, self.g, self.pred,
            self.mark, self.tmark, np.int32(self.gen), self.intree, np.int64(self.tgen),
            self.heap_k, self.heap_n, self.tree, self.ebuf, np.zeros(len(flat), np.int64),
            np.zeros(len(flat), np.int64), self.out)
        self.gen = int(gen)
        self.expanded += int(exp)
        return np.sort(self.tree[:nt]), np.unique(self.ebuf[:ne]), bool(ok)


def _hpwl(pins: list[np.ndarray], shape) -> int:
    L, R, C = shape
    allp = np.concatenate([p for p in pins if len(p)]) if any(len(p) for p in pins) else np.zeros(0, np.int64)
    if not len(allp):
        return 0
    i, j = (allp // C) % R, allp % C
    return int(i.max() - i.min() + j.max() - j.min())


def global_route(capacity: Capacity, nets: Sequence[Sequence[np.ndarray]], *,
                 names: Sequence[str] | None = None, gcell_coords: bool = False,
                 via_cost: float = 1.0, max_iterations: int = 30, present: float = 0.5,
                 present_growth: float = 2.0, history_step: float = 1.0, window: int = 4) -> GlobalRoute:
    """Route `nets` on the GCell graph of `capacity`, negotiating congestion.

    nets[i] is a list of pins, each an (n, 3) int array of routing-grid nodes (layer, row,
    col), e.g. the router's `PinSite.nodes`, or of GCell coordinates (layer, GCell row,
    GCell col) with `gcell_coords=True`; a pin with no node is left out. via_cost: a via's
    base cost in GCells of wire. present, present_growth: the present-congestion factor of
    the first pass and its growth per round (present=0: plain shortest paths first, and
    the rounds grow the factor from 1); history_step: history added per unit of
    overflow per round. window: each search first stays within the bounding box of the tree
    and its targets grown by `window` + half its span GCells (then the whole grid; -1: the
    whole grid at once). Nets are routed shortest pin bounding box first (ties: given
    order), and rerouted in that order.
    """
    t0 = time.perf_counter()
    for name, v in (("via_cost", via_cost), ("present", present), ("present_growth", present_growth),
                    ("history_step", history_step)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
    for name, v, least in (("max_iterations", max_iterations, 0), ("window", window, -1)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < least:
            raise ValueError(f"{name} must be an int >= {least}, got {v!r}")
    g = capacity.gcells
    L, R, C = g.shape
    names = [str(i) for i in range(len(nets))] if names is None else list(names)
    if len(names) != len(nets):
        raise ValueError(f"names: {len(names)} names for {len(nets)} nets")
    pins: list[list[np.ndarray]] = []
    for i, net in enumerate(nets):
        row = []
        for k, p in enumerate(net):
            a = np.asarray(p, dtype=np.int64).reshape(-1, 3)
            lim = (L, R, C) if gcell_coords else g.grid.shape
            if len(a) and ((a.min(axis=0) < 0).any() or (a.max(axis=0) >= lim).any()):
                raise ValueError(f"nets[{i}][{k}]: node outside the {'GCell' if gcell_coords else 'routing'} "
                                 f"grid {lim}")
            row.append(np.unique((a[:, 0] * R + a[:, 1]) * C + a[:, 2]) if gcell_coords else np.unique(g.flat(a)))
        pins.append(row)
    neg = _Negotiator(capacity, pins, float(via_cost), float(present), float(history_step), int(window))
    order = sorted(range(len(nets)), key=lambda i: (_hpwl(pins[i], (L, R, C)), i))
    nodes: list[np.ndarray] = [np.zeros(0, np.int64)] * len(nets)
    edges: list[np.ndarray] = [np.zeros(0, np.int64)] * len(nets)
    complete = [True] * len(nets)
    for i in order:
        nodes[i], edges[i], complete[i] = neg.route(i)
        neg.add(edges[i], +1)
    stats = GRouteStats()

    def total_over() -> np.ndarray:
        return np.maximum(neg.usage - capacity.cap, 0)

    over = total_over()
    stats.history.append(int(over.sum()))
    best = (int(over.sum()), list(nodes), list(edges), list(complete), neg.usage.copy())
    pres = float(present) if present > 0 else 1.0
    for it in range(max_iterations):
        if not over.any():
            break
        stats.iterations = it + 1
        neg.hist += neg.history_step * over
        pres *= present_growth
        neg.present = pres
        neg._update(np.arange(len(capacity.cap)))
        hot = over > 0
        ripped = [i for i in order if len(edges[i]) and hot[edges[i]].any()]
        for i in ripped:
            neg.add(edges[i], -1)
            nodes[i], edges[i], complete[i] = neg.route(i)
            neg.add(edges[i], +1)
        stats.rerouted += len(ripped)
        over = total_over()
        stats.history.append(int(over.sum()))
        if int(over.sum()) < best[0]:
            best = (int(over.sum()), list(nodes), list(edges), list(complete), neg.usage.copy())
    _, nodes, edges, complete, usage = best
    over = np.maximum(usage - capacity.cap, 0)
    _, _, ou = capacity.offsets
    stats.overflow = int(over.sum())
    stats.max_overflow = int(over.max(initial=0))
    stats.overflowed_edges = int(np.count_nonzero(over))
    stats.wirelength = int(sum(int(np.count_nonzero(e < ou)) for e in edges))
    stats.vias = int(sum(int(np.count_nonzero(e >= ou)) for e in edges))
    stats.expanded = neg.expanded
    stats.time_s = time.perf_counter() - t0
    return GlobalRoute(capacity, names, pins, nodes, edges, usage,
                       [i for i in range(len(nets)) if not complete[i]], stats)


# --------------------------------------------------------------------------- designs


def pin_nodes(design: Design, grid: GridGeometry) -> list[list[np.ndarray]]:
    """Per net, per pin, the routing-grid nodes (layer, row, col) under its copper (every
    shape of a pin with several), or the node nearest its centre when no node is under it:
    a stand-in for the router's pin sites when only the design is at hand."""
    out = []
    for net in design.nets:
        row = []
        for pin in net.pins:
            shapes = pin.shapes or (((pin.layer, pin.rect),) if pin.rect is not None else ())
            found = []
            for lname, rect in shapes:
                lay = design.layer_index(lname)
                r0, r1, c0, c1 = grid.index_window(*rect)
                if r1 > r0 and c1 > c0:
                    rr, cc = np.mgrid[r0:r1, c0:c1]
                    found.append(np.stack([np.full(rr.size, lay), rr.ravel(), cc.ravel()], axis=1))
            if not found:
                r, c = grid.nearest(*pin.centre)
                found.append(np.array([[design.layer_index(pin.layer), r, c]]))
            row.append(np.concatenate(found).astype(np.int64))
        out.append(row)
    return out


def route_design(design: Design, blocked: np.ndarray, forbidden: np.ndarray | None, *,
                 grid: GridGeometry | None = None, gcells: GCellGrid | None = None,
                 pins: list[list[np.ndarray]] | None = None, directions: str = "design",
                 via_capacity: bool = False, **kwargs) -> GlobalRoute:
    """`global_route` of every net of `design` on its rasterised grid (`blocked`,
    `forbidden` from `era_route.raster.rasterise`), GCells `default_gcells` unless given,
    pins `pin_nodes` unless given (the router passes its sites' nodes). kwargs go to
    `global_route`."""
    grid = GridGeometry.of(design) if grid is None else grid
    gcells = default_gcells(design, grid) if gcells is None else gcells
    cap = capacities(gcells, blocked, forbidden, Tech.of(design), directions=directions,
                     via_capacity=via_capacity)
    pins = pin_nodes(design, grid) if pins is None else pins
    return global_route(cap, pins, names=[n.name for n in design.nets], **kwargs)


def warmup() -> None:
    """Compile (or load from cache) the global route's kernels."""
    gk.warmup()
