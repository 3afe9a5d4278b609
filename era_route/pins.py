"""Pins on the grid: where a pin meets the grid (its entry nodes, or a stub to a node when
the pin is off the grid or too small for a node), and what its copper keeps other nets from.

`pin_site` picks the entry nodes or the stub; `StubClearance` keeps stubs clear of
obstacles, of other nets' pins and of the stubs already chosen; `pin_reservation` lists the
nodes, moves and via sites near a net's pin copper (the rules of each layer, era_route.tech),
which the router then blocks for every other net.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import LineString, Point, box

from .grid import DIRS, DOWN, UP, GridGeometry
from .model import Design, Pin
from .raster import EOL_SHRINK, keepout_clearance, local_items, near, near_rects, rects_near, via_keepouts
from .tech import Tech, edge_front, eol_fronts, line_ends, merge, rect_width, shifted, wide_part


@dataclass
class PinSite:
    """Where a pin meets the grid: its entry nodes, and its copper for the halo."""

    pin: Pin
    layer: int
    nodes: np.ndarray  # (n, 3) layer/row/col entry nodes (a rect pin: every node inside)
    stub: tuple[tuple[float, float], ...] | None  # point pin -> its node: 1 or 2 orthogonal pieces
    problem: str | None = None
    # a pin-access via (lower layer, x, y, shape) on the pin, off the grid: the pin is entered
    # from the layer above (`layer`), through the stub from the via to the node; the via is
    # `Tech.via(lower layer, shape)` (the pair's via, or an alternate that fits the pin)
    via: tuple[int, float, float, int] | None = None
    # with an access via whose pin and bottom metal fall short of the lower layer's minimum
    # area: a straight wire of that layer from the via's centre, long enough (`_area_patch`)
    patch: tuple[tuple[float, float], tuple[float, float]] | None = None
    # a rect pin too narrow for a node: its side entries, one stub per node of `nodes` (each
    # a straight piece of at most half a width from the pin's edge); the routed net keeps
    # the stubs of the entries its tree takes (`used_sites`)
    stubs: tuple[tuple[tuple[float, float], ...], ...] = ()
    # `site_copper`'s answer, built at its first call (a site never changes; a site made
    # from it by `dataclasses.replace` builds its own)
    _copper: tuple | None = field(default=None, init=False, repr=False, compare=False)


def pin_rects(design: Design, pin: Pin) -> list[tuple[int, tuple[float, float, float, float]]]:
    """(layer, rectangle) of a pin's copper shapes: its shapes, or its rect; [] for a point pin."""
    if pin.shapes:
        return [(design.layer_index(ln), r) for ln, r in pin.shapes]
    if pin.rect is not None:
        return [(design.layer_index(pin.layer), pin.rect)]
    return []


def _nm(v: float) -> int:
    return round(v / 0.001)


def stub_routes(x: float, y: float, nx: float, ny: float) -> list[tuple[tuple[float, float], ...]]:
    """The ways to run a stub from an off-grid pin (x, y) to its node (nx, ny): one straight
    piece when they share a row or column, else an L of a horizontal and a vertical piece
    (either way round). Orthogonal pieces keep the DEF inside the round-ended model (they
    end flat, extension 0), where a 45-degree piece would end in an octagon."""
    if _nm(x) == _nm(nx) or _nm(y) == _nm(ny):  # nm, as written
        return [((x, y), (nx, ny))]
    return [((x, y), (nx, y), (nx, ny)), ((x, y), (x, ny), (nx, ny))]


# the columns of `StubClearance` rows: an item's bounding box, then the distance a
# centreline, a copper polygon and an end-of-line front keep from it (less TOL)
X0, Y0, X1, Y1, NEED, NEED_METAL, NEED_FRONT = range(7)


class StubClearance:
    """What a pin stub must keep clear of, per layer: obstacles, other nets' pins and the
    stubs already chosen for other nets (the same spacing rule as everywhere)."""

    TOL = 1e-6

    def __init__(self, design: Design) -> None:
        tech = Tech.of(design)
        names = [layer.name for layer in design.layers]
        self.geoms: list[list] = [[] for _ in names]
        self.clr: list[list[float]] = [[] for _ in names]
        self.owner: list[list[int]] = [[] for _ in names]  # -1: an obstacle
        index = {n: i for i, n in reversed(list(enumerate(names)))}  # (names.index: the first)
        clear_centre: dict[tuple[int, float], float] = {}

        def clr_of(li: int, width: float) -> float:
            c = clear_centre.get((li, width))
            if c is None:
                c = clear_centre[(li, width)] = tech.clear_centre(li, width)
            return c

        polys = [o.polygon for o in design.obstacles]
        widths = shapely.bounds(np.array(polys, dtype=object)).reshape(-1, 4) if polys else np.zeros((0, 4))
        widths = np.minimum(widths[:, 2] - widths[:, 0], widths[:, 3] - widths[:, 1]).tolist()  # = rect_width
        for o, ow in zip(design.obstacles, widths):
            for li in (range(len(names)) if o.layer is None else [index[o.layer]]):
                self._add(li, o.polygon, clr_of(li, ow), -1)
        pins: list[tuple] = []  # (layer, rect or None, point or None, clearance, net): boxes made at once
        for i, net in enumerate(design.nets):
            for pin in net.pins:
                li = index[pin.layer]
                for ln, r in pin.shapes:  # a pin of several shapes: all of them (main included)
                    lj = index[ln]
                    pins.append((lj, r, None, clr_of(lj, rect_width(r)), i))
                if pin.shapes:
                    continue
                if pin.rect is not None:
                    pins.append((li, pin.rect, None, clr_of(li, rect_width(pin.rect)), i))
                else:
                    pins.append((li, None, Point(*pin.at), tech.centre_to_centre(li), i))
        rects = [r for _, r, _, _, _ in pins if r is not None]
        boxes = iter(shapely.box(*np.array(rects, dtype=float).reshape(-1, 4).T).tolist())
        for li, r, pt, c, i in pins:
            self._add(li, next(boxes) if r is not None else pt, c, i)
        self.trees = [shapely.STRtree(g) for g in self.geoms]
        # the same as arrays, for `clear` to test all the candidates near a stub at once
        self._geoms = [np.array(g, dtype=object) for g in self.geoms]
        self._owner = [np.array(o, dtype=np.int64) for o in self.owner]
        self.w_s = [tech.centre_to_centre(li) for li in range(len(names))]
        self.half = [tech.layers[li].half for li in range(len(names))]
        self.eol = [tech.layers[li].end_of_line for li in range(len(names))]
        self._table = [self._rows(li, g, np.array(c, dtype=float))  # their rows (X0 .. NEED_FRONT)
                       for li, (g, c) in enumerate(zip(self._geoms, self.clr))]
        # the largest distance any test here measures (the largest clearance)
        self.reach = max([c for clr in self.clr for c in clr] + self.w_s + [h + EOL_SHRINK for h in self.half])
        # stubs (centrelines) and access-via metal (polygons) chosen so far, per layer, and
        # their indices there hashed by cells of `cell` um so a check looks only nearby
        self.cell = 4.0 * design.grid.pitch + self.reach
        self.chosen: list[list[tuple[object, int, tuple]]] = [[] for _ in names]  # (geometry, net, its row)
        self.stubs: dict[tuple[int, int, int], list[int]] = {}
        # the access vias' cuts chosen so far, (cut polygon, net, its bounds) by (via pair, cell)
        self.cuts: dict[tuple[int, int, int], list[tuple[object, int, tuple]]] = {}

    def _cells(self, layer: int, bounds, margin: float):
        x0, y0, x1, y1 = bounds
        c = self.cell
        for ix in range(math.floor((x0 - margin) / c), math.floor((x1 + margin) / c) + 1):
            for iy in range(math.floor((y0 - margin) / c), math.floor((y1 + margin) / c) + 1):
                yield (layer, ix, iy)

    def _add(self, layer: int, geom, clearance: float, owner: int) -> None:
        self.geoms[layer].append(geom)
        self.clr[layer].append(clearance)
        self.owner[layer].append(owner)

    def _near(self, layer: int, bounds: np.ndarray, net: int) -> tuple[np.ndarray, np.ndarray]:
        """(rows, geometries) of the obstacles, pins, stubs and via metal on `layer` of nets
        other than `net` whose bounding boxes come within `reach` of the boxes `bounds`
        (n, 4) together: one query of the layer's tree and of the cells of the stubs chosen,
        for any number of candidates (every one within `reach` of a candidate among them)."""
        m = self.reach
        x0, y0 = (bounds[:, :2].min(axis=0) - m).tolist()
        x1, y1 = (bounds[:, 2:].max(axis=0) + m).tolist()
        ks = self.trees[layer].query(shapely.box(x0, y0, x1, y1))
        ks = ks[self._owner[layer][ks] != net]
        chosen = self.chosen[layer]
        got = [chosen[k] for k in sorted({k for key in self._cells(layer, (x0, y0, x1, y1), 0.0)
                                          for k in self.stubs.get(key, ())}) if chosen[k][1] != net]
        if not got:
            return self._table[layer][ks], self._geoms[layer][ks]
        return (np.concatenate([self._table[layer][ks], np.array([r for _, _, r in got])]),
                np.concatenate([self._geoms[layer][ks], _objects([g for g, _, _ in got])]))

    def _rows(self, layer: int, geoms: np.ndarray, clr: np.ndarray) -> np.ndarray:
        """Rows (X0 .. NEED_FRONT) of the obstacles and pins `geoms` on `layer` that keep
        `clr` from a wire centreline: a polygon is copper, a point a centreline (a point pin)."""
        h, tol = self.half[layer], self.TOL
        line = shapely.get_type_id(geoms) <= 1
        return np.column_stack([shapely.bounds(geoms).reshape(-1, 4), clr - 0.0 - tol, clr - h - tol,
                                np.where(line, h, 0.0) + EOL_SHRINK - tol])

    def _chosen_row(self, layer: int, bounds: tuple, metal: bool) -> tuple:
        """The row (X0 .. NEED_FRONT) of a stub (centreline) or of via metal (`metal`)
        chosen on `layer`."""
        h, w_s, tol = self.half[layer], self.w_s[layer], self.TOL
        return (*bounds, w_s - h * (0 + metal) - tol, w_s - h * (1 + metal) - tol,
                (0.0 if metal else h) + EOL_SHRINK - tol)

    # a gap between bounding boxes is at most the distance between what they bound; it is
    # compared with a clearance with this margin, for rounding (far below TOL)
    GAP_TOL = 1e-9

    def _keep(self, layer: int, geoms: np.ndarray, bounds: np.ndarray, net: int, kind: int) -> np.ndarray:
        """Per geoms[i] (bounding box bounds[i]) of `net`, whether it keeps from everything
        of other nets near it the distance its row's column `kind` asks. The exact distance
        is measured only where the gap between the bounding boxes is smaller, and first,
        for each geometry, to the one whose gap falls furthest short (it nearly always
        decides a geometry that fails), then to the rest of those that have not failed."""
        rows, others = self._near(layer, bounds, net)
        need = rows[:, kind]
        gap = _gaps(bounds, rows)
        i, j = np.nonzero(gap < need + self.GAP_TOL)
        out = np.ones(len(geoms), dtype=bool)
        if not len(i):
            return out
        order = np.lexsort((gap[i, j] - need[j], i))  # by geometry, the shortest gap first
        i, j = i[order], j[order]
        lead = np.ones(len(i), dtype=bool)  # each geometry's first pair
        lead[1:] = i[1:] != i[:-1]
        for part in (lead, ~lead):
            part = part & out[i]  # (the rest: only of the geometries that have not failed)
            a, b = i[part], j[part]
            out[a[shapely.distance(geoms[a], others[b]) < need[b]]] = False
        return out

    def clear(self, layer: int, stub, net: int, metal: bool = False, own=None) -> bool:
        """Whether a stub (centreline) of `net` on `layer` keeps its spacing; with `metal`,
        `stub` is a copper polygon (an access via's metal) instead, and `own` the net's pin
        copper it lands on, if any (its line ends inside it have no end-of-line front).
        Measures the exact distance only to what the bounding boxes bring within the
        clearance (`_keep`)."""
        return bool(self.clear_all(layer, _objects([stub]), net, metal, own)[0])

    def clear_all(self, layer: int, stubs: np.ndarray, net: int, metal: bool = False, own=None) -> np.ndarray:
        """`clear` of each of `stubs` (an array of geometries) at once: one look-up of what
        lies near them all (`_near`)."""
        if not len(stubs):
            return np.ones(0, dtype=bool)
        ok = self._keep(layer, stubs, shapely.bounds(stubs).reshape(-1, 4), net, NEED_METAL if metal else NEED)
        if metal:
            for i in np.flatnonzero(ok).tolist():
                ok[i] = self._fronts_clear(layer, stubs[i], net, own)
        return ok

    def first_clear(self, layer: int, pieces: list, net: int) -> int | None:
        """Index of the first of `pieces` that is `clear` on `layer` for `net`, None if
        none is: each the points of a centreline (one point: a wire end at a node), or None
        for one that needs no test. Tested in batches that grow (1, 4, 16, 64, ...): most
        pins take one of their first candidates, crowded ones go through them all."""
        start, size = 0, 1
        while start < len(pieces):
            part = pieces[start:start + size]
            ok = np.ones(len(part), dtype=bool)
            tested = [i for i, pts in enumerate(part) if pts is not None]
            if tested:
                ok[tested] = self.clear_all(layer, centrelines([part[i] for i in tested]), net)
            for i in np.flatnonzero(ok).tolist():
                if part[i] is not None and len(part[i]) > 1 and not self._stub_fronts_clear(layer, part[i], net):
                    ok[i] = False
                else:
                    break  # the first that is clear is taken
            if ok.any():
                return start + int(np.argmax(ok))
            start, size = start + size, 4 * size
        return None

    def _stub_fronts_clear(self, layer: int, pts, net: int) -> bool:
        """Whether no foreign copper overlaps the end-of-line fronts of a stub's line ends
        other than the one at its first point (the pin's point, edge or access via, whose
        front the pin's reservation holds, `pin_fronts`): its far end, a line end where the
        net's wire leaves the node back over the stub, and the tab of a short second piece."""
        rule = self.eol[layer]
        if rule is None or 2.0 * self.half[layer] >= rule.width:
            return True
        (px, py), t = pts[0], 1e-9
        fronts = []
        for part in shapely.get_parts(shapely.union_all(_stub_pieces(pts, self.half[layer]))):
            for side, at, lo, hi in _line_ends(part, rule):
                if side in ("left", "right"):
                    if abs(at - px) <= t and lo - t <= py <= hi + t:
                        continue
                elif abs(at - py) <= t and lo - t <= px <= hi + t:
                    continue
                fronts.append(edge_front(side, at, lo, hi, rule, EOL_SHRINK))
        if not fronts:
            return True
        bounds = np.array(fronts, dtype=float).reshape(-1, 4)
        return bool(self._keep(layer, shapely.box(*bounds.T), bounds, net, NEED_FRONT).all())

    def _fronts_clear(self, layer: int, metal, net: int, own=None) -> bool:
        """Whether no foreign copper overlaps the end-of-line fronts of a via's metal (but
        for its line ends inside `own`, the net's pin copper there: merged, no line end)."""
        rule = self.eol[layer]
        x0, y0, x1, y1 = metal.bounds
        grown = None if own is None else own.buffer(1e-9)
        fronts = []
        for f in eol_fronts(metal.bounds, rule, EOL_SHRINK):
            if own is not None:
                fx0, fy0, fx1, fy1 = f
                if fx1 <= x0 + 2 * EOL_SHRINK:  # the left side's front: the edge at x0
                    edge = LineString([(x0, y0), (x0, y1)])
                elif fx0 >= x1 - 2 * EOL_SHRINK:
                    edge = LineString([(x1, y0), (x1, y1)])
                elif fy1 <= y0 + 2 * EOL_SHRINK:
                    edge = LineString([(x0, y0), (x1, y0)])
                else:
                    edge = LineString([(x0, y1), (x1, y1)])
                if grown.contains(edge):
                    continue
            fronts.append(f)
        if not fronts:
            return True
        bounds = np.array(fronts, dtype=float).reshape(-1, 4)
        return bool(self._keep(layer, shapely.box(*bounds.T), bounds, net, NEED_FRONT).all())

    def add_stub(self, layer: int, stub, net: int, metal: bool = False) -> None:
        bounds = stub.bounds
        k = len(self.chosen[layer])
        self.chosen[layer].append((stub, net, self._chosen_row(layer, bounds, metal)))
        for key in self._cells(layer, bounds, 0.0):
            self.stubs.setdefault(key, []).append(k)

    def cut_clear(self, pair: int, cut, spacing: float) -> bool:
        """Whether an access via's cut keeps the cut spacing from the access vias chosen
        (the exact distance measured only where the bounding boxes come that close)."""
        if spacing <= 0:
            return True
        need = spacing - self.TOL
        x0, y0, x1, y1 = bounds = cut.bounds
        for key in self._cells(pair, bounds, spacing):
            for other, _, (a0, b0, a1, b1) in self.cuts.get(key, ()):
                gap = math.hypot(max(a0 - x1, x0 - a1, 0.0), max(b0 - y1, y0 - b1, 0.0))
                if gap < need + self.GAP_TOL and shapely.distance(cut, other) < need:
                    return False
        return True

    def add_cut(self, pair: int, cut, net: int) -> None:
        bounds = cut.bounds
        for key in self._cells(pair, bounds, 0.0):
            self.cuts.setdefault(key, []).append((cut, net, bounds))


def _gaps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(len(a), len(b)) gaps between the boxes a[i] and b[j] (rows x0, y0, x1, y1): 0 where
    they meet, and never more than the distance between anything inside them."""
    gx = np.maximum(np.maximum(b[None, :, 0] - a[:, None, 2], a[:, None, 0] - b[None, :, 2]), 0.0)
    gy = np.maximum(np.maximum(b[None, :, 1] - a[:, None, 3], a[:, None, 1] - b[None, :, 3]), 0.0)
    return np.hypot(gx, gy)


def _objects(geoms: list) -> np.ndarray:
    """`geoms` as a 1-d object array (for shapely's vectorised functions)."""
    out = np.empty(len(geoms), dtype=object)
    out[:] = geoms
    return out


def centrelines(pieces: list) -> np.ndarray:
    """Geometries of centrelines given by their points: a point for one, else a line."""
    out = np.empty(len(pieces), dtype=object)
    lines = [i for i, pts in enumerate(pieces) if len(pts) > 1]
    points = [i for i, pts in enumerate(pieces) if len(pts) == 1]
    if lines:
        coords = [xy for i in lines for xy in pieces[i]]
        at = np.repeat(np.arange(len(lines)), [len(pieces[i]) for i in lines])  # each point's line
        out[lines] = shapely.linestrings(coords, indices=at)
    if points:
        out[points] = shapely.points([pieces[i][0] for i in points])
    return out


def _window_nodes(grid: GridGeometry, rect) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of the nodes of `grid.index_window(*rect)`, row by row."""
    r0, r1, c0, c1 = grid.index_window(*rect)
    nr, nc = max(r1 - r0, 0), max(c1 - c0, 0)
    return (np.repeat(np.arange(r0, r0 + nr, dtype=np.int64), nc),
            np.tile(np.arange(c0, c0 + nc, dtype=np.int64), nr))


def _any_clear(nodes: np.ndarray, grid: GridGeometry, foreign: "StubClearance", net: int) -> bool:
    """Whether a wire end of `net` may sit on one of `nodes` (layer, row, col): clear of
    other nets' pins and stubs. A pin whose nodes all sit too close to a neighbour (a grid
    node off the pin's middle) is reached by a stub instead."""
    xs, ys = grid.xy(nodes[:, 1], nodes[:, 2])
    for lay in np.unique(nodes[:, 0]).tolist():  # (any node will do: the layers in any order)
        on = nodes[:, 0] == lay
        if foreign.first_clear(lay, [((x, y),) for x, y in zip(xs[on].tolist(), ys[on].tolist())], net) is not None:
            return True
    return False


def pin_site(design: Design, grid: GridGeometry, hard_blocked: np.ndarray, foreign: "StubClearance",
             net: int, pin: Pin) -> PinSite:
    """Entry nodes of a pin of net `net`: the free nodes (not `hard_blocked`) inside a rect
    pin; for a point pin (or a rect holding no free node that a wire end may take, clear of
    other nets' pins) the nearest free node whose stub (one or two orthogonal pieces) keeps
    clear of obstacles and of other nets' pins and stubs (`foreign`, which records the stub
    chosen)."""
    d, g = design, grid
    layer = d.layer_index(pin.layer)
    _, R, C = hard_blocked.shape
    if pin.shapes:  # several shapes, maybe on several layers: the free nodes inside any
        found = []
        for ln, r in pin.shapes:
            li = d.layer_index(ln)
            rr, cc = _window_nodes(g, r)
            free = ~hard_blocked[li, rr, cc]
            found.append((li * R + rr[free]) * C + cc[free])
        code = np.unique(np.concatenate(found).astype(np.int64))  # sorted by (layer, row, col)
        nodes = np.stack([code // (R * C), code // C % R, code % C], axis=1)
        if _any_clear(nodes, grid, foreign, net):
            return PinSite(pin, layer, nodes, None)
    elif pin.rect is not None:
        rr, cc = _window_nodes(g, pin.rect)
        free = ~hard_blocked[layer, rr, cc]
        nodes = np.stack([np.full(free.sum(), layer, dtype=np.int64), rr[free], cc[free]], axis=1)
        if _any_clear(nodes, grid, foreign, net):
            return PinSite(pin, layer, nodes, None)
    if pin.rect is not None:
        side = _side_entries(design, grid, hard_blocked, layer, foreign, net, pin)
        if side is not None:
            return side
    x, y = pin.centre
    reach = 3
    rr, cc, xs, ys = _free_nodes_near(g, hard_blocked, layer, x, y, reach)
    if pin.rect is not None:  # a rect too small for a node: the stub leaves its edge
        px = np.clip(xs, pin.rect[0], pin.rect[2])
        py = np.clip(ys, pin.rect[1], pin.rect[3])
    else:
        px, py = np.full(len(xs), x), np.full(len(ys), y)
    order = np.lexsort((cc, rr, np.hypot(xs - px, ys - py)))  # nearest first, ties by row/col
    tries: list[tuple[int, tuple | None]] = []  # (node, the stub's points), in the order they are tried
    for k in order.tolist():
        nx, ny = float(xs[k]), float(ys[k])
        x, y = float(px[k]), float(py[k])
        if _nm(nx) == _nm(x) and _nm(ny) == _nm(y):  # the pin is on the node (as written, in nm)
            if pin.rect is None:  # a point pin: taken as it is
                tries.append((k, None))
                break
            tries.append((k, ((nx, ny),)))  # a node of a crowded pin: a wire end there may be too close to a neighbour
        else:
            tries += [(k, pts) for pts in stub_routes(x, y, nx, ny)]
    t = foreign.first_clear(layer, [pts for _, pts in tries], net)
    if t is not None:
        k, pts = tries[t]
        node = np.array([[layer, int(rr[k]), int(cc[k])]], dtype=np.int64)
        if pts is None or len(pts) == 1:
            return PinSite(pin, layer, node, None)
        foreign.add_stub(layer, LineString(pts), net)
        return PinSite(pin, layer, node, pts)
    got = access_via(design, grid, hard_blocked, foreign, net, pin)
    if got is not None:
        return got
    cx, cy = pin.centre
    return PinSite(pin, layer, np.zeros((0, 3), dtype=np.int64), None,
                    f"pin {pin.path} at ({cx:g}, {cy:g}) has no free grid node within "
                    f"{reach} pitches that a stub can reach clear of obstacles and "
                    f"other nets' pins")


def _side_entries(design: Design, grid: GridGeometry, hard_blocked: np.ndarray, layer: int,
                  foreign: "StubClearance", net: int, pin: Pin) -> PinSite | None:
    """A rect pin too narrow for a node entered from the side: every free node whose stub
    to the pin's edge is one straight piece no longer than half the layer's width and
    clear (`foreign`), nearest first (ties by row, column), when there are at least two
    (None otherwise). One entry at one end of a tall pin would make the wire run along the
    pin's side to leave it the other way, merged with the pin into copper wider than
    either; with an entry beside every row the connection stops at the first one it
    reaches (`router._trimmed`)."""
    half = Tech.of(design).layers[layer].half
    x0, y0, x1, y1 = pin.rect
    (r0, c0), (r1, c1) = grid.nearest(x0, y0), grid.nearest(x1, y1)
    rr, cc, xs, ys = _free_nodes_in(grid, hard_blocked, layer, r0 - 1, r1 + 1, c0 - 1, c1 + 1)
    px, py = np.clip(xs, x0, x1), np.clip(ys, y0, y1)
    order = np.lexsort((cc, rr, np.hypot(xs - px, ys - py)))
    entries, stubs = [], []
    for k in order.tolist():
        nx, ny, x, y = float(xs[k]), float(ys[k]), float(px[k]), float(py[k])
        if _nm(nx) == _nm(x) and _nm(ny) == _nm(y):
            return None  # a node on the pin's edge: entered there (pin_site)
        if (_nm(nx) != _nm(x) and _nm(ny) != _nm(y)) or math.hypot(nx - x, ny - y) > half + 1e-9:
            continue
        entries.append((layer, int(rr[k]), int(cc[k])))
        stubs.append(((x, y), (nx, ny)))
    lines = centrelines(stubs)
    ok = foreign.clear_all(layer, lines, net).tolist()
    entries = [e for e, keep in zip(entries, ok) if keep]
    stubs = [pts for pts, keep in zip(stubs, ok) if keep]
    if len(entries) < 2:
        return None
    for line in lines[ok]:
        foreign.add_stub(layer, line, net)
    return PinSite(pin, layer, np.array(entries, dtype=np.int64), None, stubs=tuple(stubs))


def used_sites(sites: list[PinSite], paths: list[np.ndarray]) -> list[PinSite]:
    """The sites as a net routed along `paths` has them: a site with side entries (`stubs`)
    becomes one site per entry node the paths pass through, each with that entry's stub
    (its first entry if they pass through none); other sites as they are."""
    if not any(site.stubs for site in sites):
        return sites
    on = {tuple(int(v) for v in cell) for path in paths for cell in path}
    out = []
    for site in sites:
        if not site.stubs:
            out.append(site)
            continue
        hit = [k for k in range(len(site.nodes)) if tuple(int(v) for v in site.nodes[k]) in on] or [0]
        out += [dataclasses.replace(site, nodes=site.nodes[k:k + 1], stub=site.stubs[k], stubs=()) for k in hit]
    return out


def access_via(design: Design, grid: GridGeometry, hard_blocked: np.ndarray, foreign: StubClearance,
                net: int, pin: Pin, reach: int = 3) -> PinSite | None:
    """A pin-access via for a pin no grid node of its own layer can reach: a via at the
    centre of one of the pin's shapes whose bottom metal lies inside the shape (or keeps
    clear of other nets' copper), whose top metal keeps clear on the layer above, joined
    there by a stub of one or two orthogonal pieces to the nearest free node (within
    `reach` pitches). The pair's via is tried first, then its alternate shapes (a LEF's
    other vias), at each shape. A pin whose copper there falls short of its layer's minimum
    area gets an area patch (`_area_patch`). Records the via's metal, cut, stub and patch in
    `foreign`."""
    tech = Tech.of(design)
    die = _die_area(design.die)
    shapes = pin_rects(design, pin)
    if pin.at is not None and not shapes:
        shapes = [(design.layer_index(pin.layer), (pin.at[0], pin.at[1], pin.at[0], pin.at[1]))]
    stub_at: dict[tuple, tuple | None] = {}  # (layer, x, y) -> `_stub_from` there: the same for every via shape
    for lay, r in shapes:
        x, y = (r[0] + r[2]) / 2.0, (r[1] + r[3]) / 2.0
        x, y = _nm(x) * 0.001, _nm(y) * 0.001  # on the nanometre grid the layout is written on
        pad = shapely.box(*r)
        grown = pad.buffer(1e-9)
        for v in tech.shapes(lay):
            bottom, top, cut = (shapely.box(*shifted(m, x, y)) for m in (v.bottom, v.top, v.cut))
            if not (die.contains(bottom) and die.contains(top)):
                continue  # its metal would leave the die
            inside = grown.contains(bottom)
            if not (inside or foreign.clear(lay, bottom, net, metal=True, own=pad)) \
                    or not foreign.clear(lay + 1, top, net, metal=True) \
                    or not foreign.cut_clear(lay, cut, v.cut_spacing):
                continue
            up = lay + 1
            if (up, x, y) not in stub_at:
                stub_at[(up, x, y)] = _stub_from(grid, hard_blocked, foreign, up, x, y, net, reach)
            if stub_at[(up, x, y)] is None:
                continue
            node, pts = stub_at[(up, x, y)]
            if not inside:
                foreign.add_stub(lay, bottom, net, metal=True)
            foreign.add_stub(up, top, net, metal=True)
            if pts is not None:
                foreign.add_stub(up, LineString(pts), net)
            foreign.add_cut(lay, cut, net)
            patch = _area_patch(tech, foreign, net, lay, x, y, bottom,
                                [box(*q) for on, q in shapes if on == lay], die)
            return PinSite(pin, up, node, pts, via=(lay, x, y, v.alt), patch=patch)
    return None


@functools.lru_cache(maxsize=4)
def _die_area(die: tuple[float, float, float, float]):
    """The die grown by 1e-6, which access-via metal stays inside (prepared: every access
    via asks)."""
    area = box(*die).buffer(1e-6)
    shapely.prepare(area)
    return area


def _stub_from(grid: GridGeometry, hard_blocked: np.ndarray, foreign: StubClearance, layer: int,
               x: float, y: float, net: int, reach: int) -> tuple[np.ndarray, tuple | None] | None:
    """(node, stub points) of the nearest free node of `layer` within `reach` pitches of an
    access via at (x, y) that a stub (one or two orthogonal pieces) reaches clear
    (`foreign`), ties by row and column; stub None: the via sits on the node. None if none."""
    rr, cc, xs, ys = _free_nodes_near(grid, hard_blocked, layer, x, y, reach)
    tries: list[tuple[int, tuple | None]] = []  # (node, the stub's points: None on the via), in order
    for k in np.lexsort((cc, rr, np.hypot(xs - x, ys - y))).tolist():
        nx, ny = float(xs[k]), float(ys[k])
        if _nm(nx) == _nm(x) and _nm(ny) == _nm(y):
            tries.append((k, None))
            break  # the via on a node: taken
        tries += [(k, pts) for pts in stub_routes(x, y, nx, ny)]
    t = foreign.first_clear(layer, [pts for _, pts in tries], net)
    if t is None:
        return None
    k, pts = tries[t]
    return np.array([[layer, int(rr[k]), int(cc[k])]], dtype=np.int64), pts


MIN_AREA_MARGIN = 1.01  # copper must clear a minimum area by 1 % (the writers round to the DEF grid)
MAX_PATCH = 2.0  # um: the longest area patch tried


def _area_patch(tech: Tech, foreign: StubClearance, net: int, lay: int, x: float, y: float, bottom,
                pads: list, die):
    """The centreline ((x, y), end) of the shortest straight wire of layer `lay` from an
    access via's centre that brings the pin's copper there (its shapes on `lay`, `pads`, and
    the via's bottom metal) up to the layer's minimum area, clear of other nets' copper and
    its end-of-line fronts; along the bottom metal's long side first. None when the copper
    already has the area, or when no such wire fits (the checker then reports it)."""
    if not tech.layers[lay].min_area:
        return None
    need = tech.layers[lay].min_area * MIN_AREA_MARGIN
    own = shapely.union_all(pads + [bottom])
    if own.area >= need:
        return None
    h = tech.layers[lay].half
    bx0, by0, bx1, by1 = bottom.bounds
    along = [(0, 1), (0, -1), (1, 0), (-1, 0)]
    if bx1 - bx0 > by1 - by0:
        along = along[2:] + along[:2]

    def wire(dx, dy, nm):  # the centreline, its end on the nanometre grid
        return ((x, y), ((_nm(x) + dx * nm) * 0.001, (_nm(y) + dy * nm) * 0.001))

    def area(dx, dy, nm):  # as the DEF draws it: flat ends
        return own.union(LineString(wire(dx, dy, nm)).buffer(h, cap_style="flat")).area

    for dx, dy in along:
        hi = _nm(MAX_PATCH)
        if area(dx, dy, hi) < need:
            continue
        lo = 0
        while hi - lo > 1:  # the area grows with the length: the shortest that reaches it
            mid = (lo + hi) // 2
            lo, hi = (lo, mid) if area(dx, dy, mid) >= need else (mid, hi)
        pts = wire(dx, dy, hi)
        metal = LineString(pts).buffer(h)  # the router's model (round ends), around the flat-ended copper
        if die.contains(metal) and foreign.clear(lay, metal, net, metal=True, own=own):
            foreign.add_stub(lay, metal, net, metal=True)
            return pts
    return None


def _free_nodes_near(grid: GridGeometry, hard_blocked: np.ndarray, layer: int, x: float, y: float,
                     reach: int):
    """(rows, cols, xs, ys) of the nodes of `layer` within `reach` pitches of the node
    nearest (x, y) that obstacles leave free."""
    r, c = grid.nearest(x, y)
    return _free_nodes_in(grid, hard_blocked, layer, r - reach, r + reach, c - reach, c + reach)


def _free_nodes_in(grid: GridGeometry, hard_blocked: np.ndarray, layer: int, r0: int, r1: int, c0: int, c1: int):
    """(rows, cols, xs, ys) of the nodes of `layer` in rows r0..r1 and cols c0..c1
    (inclusive, clamped into the grid) that obstacles leave free."""
    rr, cc = np.mgrid[max(r0, 0):min(r1 + 1, grid.rows), max(c0, 0):min(c1 + 1, grid.cols)]
    rr, cc = rr.ravel(), cc.ravel()
    free = ~hard_blocked[layer, rr, cc]
    rr, cc = rr[free], cc[free]
    xs, ys = grid.xy(rr, cc)
    return rr, cc, xs, ys


def access_cut_sites(tech: Tech, grid: GridGeometry, site: PinSite):
    """(pair, rows, cols) of the via sites whose cut would come closer than the cut spacing
    to the cut of the site's pin-access via; None without one (or without a cut spacing)."""
    if site.via is None:
        return None
    lay, x, y, alt = site.via
    v = tech.via(lay, alt)
    if v.cut_spacing <= 0:
        return None
    rr, cc = rects_near(box(*shifted(v.cut, x, y)), grid, tech.via(lay).cut, v.cut_spacing)
    return lay, rr, cc


def site_copper(design: Design, site: PinSite) -> tuple[tuple[object, bool, int], ...]:
    """(geometry, is_centreline, layer) of all the copper of a pin as the router joins it:
    its shapes, the point of a point pin, an access via's metal, and the stub (`design` is
    the site's own: the answer is kept on the site)."""
    if site._copper is None:
        site._copper = tuple(_site_copper(design, site))
    return site._copper


def _site_copper(design: Design, site: PinSite) -> list[tuple[object, bool, int]]:
    pin = site.pin
    tech = Tech.of(design)
    pin_layer = design.layer_index(pin.layer)
    out: list[tuple[object, bool, int]] = []
    if pin.shapes:
        out += [(box(*r), False, design.layer_index(ln)) for ln, r in pin.shapes]
    elif pin.rect is not None:
        out.append((box(*pin.rect), False, pin_layer))
    elif site.stub is None or site.via is not None:  # a point pin (a stub from it covers it)
        out.append((Point(*pin.at), True, pin_layer))
    if site.via is not None:
        lay, x, y, alt = site.via
        v = tech.via(lay, alt)
        for rect, on in ((v.bottom, lay), (v.top, lay + 1)):
            out.append((box(*shifted(rect, x, y)), False, on))
    if site.stub is not None:
        out.append((LineString(site.stub), True, site.layer))
    out += [(LineString(pts), True, site.layer) for pts in site.stubs]  # all, until one is taken
    if site.patch is not None:
        out.append((LineString(site.patch), True, site.via[0]))
    return out


def pin_fronts(design: Design, site: PinSite) -> list[tuple[int, tuple[float, float, float, float]]]:
    """(layer, front) of the end-of-line fronts (`tech.eol_fronts`, shrunk by EOL_SHRINK) of
    a pin's copper as the router joins it, which no other net may overlap once the net is
    routed: the line ends of the union of the pin's rectangles on each layer (edges shorter
    than the rule's width whose two corners both turn outward), the sides of an access via's
    metal, the flat end of a stub at the pin's point, and for a point pin without a stub the
    flat end of a wire arriving from any of the four orthogonal directions."""
    pin = site.pin
    tech = Tech.of(design)

    def rule(lay):
        return tech.layers[lay].end_of_line

    out: list[tuple[int, tuple[float, float, float, float]]] = []
    rects = pin_rects(design, pin)
    for lay in sorted({lay for lay, _ in rects}):
        if rule(lay) is None:
            continue
        mine = [r for l, r in rects if l == lay]
        if len(mine) == 1:
            out += [(lay, f) for f in eol_fronts(mine[0], rule(lay), EOL_SHRINK)]
            continue
        for part in shapely.get_parts(shapely.union_all([box(*r) for r in mine])):
            out += [(lay, f) for f in _polygon_fronts(part, rule(lay), EOL_SHRINK)]
    if site.via is not None:
        lay, x, y, alt = site.via
        v = tech.via(lay, alt)
        for rect, on in ((v.bottom, lay), (v.top, lay + 1)):
            out += [(on, f) for f in eol_fronts(shifted(rect, x, y), rule(on), EOL_SHRINK)]
        if site.patch is not None:  # its copper as the GDS draws it, round end and all
            metal = LineString(site.patch).buffer(tech.layers[lay].half)
            out += [(lay, f) for f in eol_fronts(metal.bounds, rule(lay), EOL_SHRINK)]
    lay = site.layer
    h = tech.layers[lay].half
    eol = rule(lay)
    if eol is not None and 2.0 * h < eol.width and not rects and site.via is None:
        if site.stub is not None:  # the stub ends flat at the pin's point, facing away from the stub
            (x, y), (nx, ny) = site.stub[0], site.stub[1]
            ends = [("left" if nx > x else "right", x, y)] if y == ny else [("bottom" if ny > y else "top", x, y)]
        else:
            x, y = pin.at
            ends = [(side, x, y) for side in ("left", "right", "bottom", "top")]
        for side, x, y in ends:
            at, lo = (x, y) if side in ("left", "right") else (y, x)
            out.append((lay, edge_front(side, at, lo - h, lo + h, eol, EOL_SHRINK)))
    if eol is not None and 2.0 * h < eol.width:
        seen = set(out)
        out += [(lay, f) for f in _stub_fronts(design, site, eol) if (lay, f) not in seen]
    return out


def _stub_fronts(design: Design, site: PinSite, eol) -> list[tuple[float, float, float, float]]:
    """The end-of-line fronts of a site's stubs as the GDS and DEF draw them, one flush-ended
    piece per straight run, merged with the pin's shapes and the access via's metal on the
    stub's layer: the far end of a stub, which is a line end where the net's wire leaves
    its node back over the stub, and the tab that a short second piece makes beside the
    first (the half width of an L-shaped stub's last piece reaches past the first piece's
    flush end). Reserved like the pin's own fronts, so no other net's copper comes in front
    of them, whichever way the net's wire leaves."""
    lay = site.layer
    h = Tech.of(design).layers[lay].half
    runs = ([site.stub] if site.stub is not None else []) + list(site.stubs)
    pieces = [piece for pts in runs for piece in _stub_pieces(pts, h)]
    if not pieces:
        return []
    pieces += [box(*r) for on, r in pin_rects(design, site.pin) if on == lay]
    if site.via is not None and site.via[0] + 1 == lay:
        v = Tech.of(design).via(site.via[0], site.via[3])
        pieces.append(box(*shifted(v.top, site.via[1], site.via[2])))
    out = []
    for part in shapely.get_parts(shapely.union_all(pieces)):
        out += _polygon_fronts(part, eol, EOL_SHRINK)
    return out


class _ForeignPinInteriors:
    """Which grid nodes lie so deep inside a pin rectangle of another net that a wire there
    (its disc of half a width) stays inside the pin: such a wire adds no copper in front of
    a neighbouring pin's line end that the design's pins do not put there already."""

    def __init__(self, design: Design, grid: GridGeometry, nets: list[list[PinSite]]) -> None:
        tech = Tech.of(design)
        self.grid = grid
        per_layer: dict[int, list[tuple[tuple, int]]] = {}
        raw: dict[int, list[tuple[tuple, int]]] = {}
        for n, sites in enumerate(nets):
            for site in sites:
                for lay, r in pin_rects(design, site.pin):
                    h = tech.layers[lay].half - StubClearance.TOL
                    raw.setdefault(lay, []).append((tuple(r), n))
                    if r[2] - r[0] >= 2 * h and r[3] - r[1] >= 2 * h:
                        per_layer.setdefault(lay, []).append(((r[0] + h, r[1] + h, r[2] - h, r[3] - h), n))
        self.rects = {lay: np.array([r for r, _ in v], dtype=float) for lay, v in per_layer.items()}
        self.owner = {lay: np.array([o for _, o in v], dtype=np.int64) for lay, v in per_layer.items()}
        self.trees = {lay: shapely.STRtree(shapely.box(*a.T)) for lay, a in self.rects.items()}
        self.raw = {lay: np.array([r for r, _ in v], dtype=float) for lay, v in raw.items()}
        self.raw_owner = {lay: np.array([o for _, o in v], dtype=np.int64) for lay, v in raw.items()}
        self.raw_trees = {lay: shapely.STRtree(shapely.box(*a.T)) for lay, a in self.raw.items()}
        self.tech = tech

    def via_inside(self, lay: int, pair: int, rr: np.ndarray, cc: np.ndarray, net: int) -> np.ndarray:
        """Per via site of `pair`, whether its metal on `lay` lies inside a pin rectangle of a
        net other than `net` (then it adds no copper in front of a neighbouring line end)."""
        out = np.zeros(len(rr), dtype=bool)
        if lay not in self.raw_trees or not len(rr):
            return out
        m = self.tech.via(pair).metal(lay)
        xs, ys = self.grid.xy(rr, cc)
        pi, ri = self.raw_trees[lay].query(shapely.points(xs + m[0], ys + m[1]), predicate="intersects")
        r = self.raw[lay][ri]
        t = StubClearance.TOL
        ok = (self.raw_owner[lay][ri] != net) & (xs[pi] + m[2] <= r[:, 2] + t) & (ys[pi] + m[3] <= r[:, 3] + t)
        out[pi[ok]] = True
        return out

    def via_covered(self, lay: int, pair: int, rr: np.ndarray, cc: np.ndarray, net: int) -> np.ndarray:
        """Per via site of `pair`, whether every line end of its metal on `lay` lies inside a
        pin rectangle of a net other than `net`: merged with that pin it has no line end, so
        the end-of-line fronts of its metal do not apply."""
        out = np.zeros(len(rr), dtype=bool)
        rule = self.tech.layers[lay].end_of_line
        if lay not in self.raw_trees or not len(rr) or rule is None:
            return out
        m = self.tech.via(pair).metal(lay)
        edges = []
        if m[3] - m[1] < rule.width:
            edges += [((m[0], m[1]), (m[0], m[3])), ((m[2], m[1]), (m[2], m[3]))]
        if m[2] - m[0] < rule.width:
            edges += [((m[0], m[1]), (m[2], m[1])), ((m[0], m[3]), (m[2], m[3]))]
        xs, ys = self.grid.xy(rr, cc)
        out[:] = True
        t = StubClearance.TOL
        for (ax, ay), (bx, by) in edges:
            pi, ri = self.raw_trees[lay].query(shapely.points(xs + ax, ys + ay), predicate="intersects")
            r = self.raw[lay][ri]
            ok = (self.raw_owner[lay][ri] != net) & (r[:, 0] - t <= xs[pi] + bx) & (xs[pi] + bx <= r[:, 2] + t) \
                & (r[:, 1] - t <= ys[pi] + by) & (ys[pi] + by <= r[:, 3] + t)
            hit = np.zeros(len(rr), dtype=bool)
            hit[pi[ok]] = True
            out &= hit
        return out

    def nodes(self, lay: int, rr: np.ndarray, cc: np.ndarray, net: int, same_as=None) -> np.ndarray:
        """Per node, whether it is inside (the shrunk) pin rectangle of a net other than `net`;
        with `same_as` = the other ends of moves, inside the same rectangle as that end."""
        out = np.zeros(len(rr), dtype=bool)
        if lay not in self.trees or not len(rr):
            return out
        xs, ys = self.grid.xy(rr, cc)
        pi, ri = self.trees[lay].query(shapely.points(xs, ys), predicate="intersects")
        ok = self.owner[lay][ri] != net
        pi, ri = pi[ok], ri[ok]
        if same_as is not None:
            ax, ay = self.grid.xy(*same_as)
            r = self.rects[lay][ri]
            ok = (r[:, 0] <= ax[pi]) & (ax[pi] <= r[:, 2]) & (r[:, 1] <= ay[pi]) & (ay[pi] <= r[:, 3])
            pi = pi[ok]
        out[pi] = True
        return out


def _stub_pieces(pts, h: float) -> list:
    """A stub's copper as the writers draw it: one flush-ended piece of half width `h` per
    straight run (no joins)."""
    out = []
    for (ax, ay), (bx, by) in zip(pts, pts[1:]):
        if ax == bx and ay != by:
            out.append(box(ax - h, min(ay, by), ax + h, max(ay, by)))
        elif ay == by and ax != bx:
            out.append(box(min(ax, bx), ay - h, max(ax, bx), ay + h))
        elif ax != bx:  # a 45-degree piece: its axis-aligned edges are what a front needs
            out.append(LineString([(ax, ay), (bx, by)]).buffer(h, cap_style="flat"))
    return out


def _polygon_fronts(poly, rule, shrink: float) -> list[tuple[float, float, float, float]]:
    """`tech.eol_fronts` of the axis-aligned line ends of a polygon."""
    return [edge_front(side, at, lo, hi, rule, shrink) for side, at, lo, hi in _line_ends(poly, rule)]


LINE_END_TURN = 89.99  # degrees: the corners of a pin's line ends (axis-aligned copper) turn outward 90


def _line_ends(poly, rule) -> list[tuple[str, float, float, float]]:
    """(side, at, lo, hi) of each axis-aligned line end of a polygon (`tech.line_ends`: an
    edge shorter than the rule's width whose two corners both turn outward), as
    `tech.edge_front` takes it."""
    out = []
    for (ax, ay), (bx, by) in line_ends(poly, rule.width, LINE_END_TURN):
        ax, ay, bx, by = float(ax), float(ay), float(bx), float(by)
        if ay == by:  # going +x the interior is above: a bottom line end
            out.append(("bottom" if ax < bx else "top", ay, min(ax, bx), max(ax, bx)))
        elif ax == bx:  # going +y the interior is to the left: a right line end
            out.append(("right" if ay < by else "left", ax, min(ay, by), max(ay, by)))
    return out


def _rect_copper(design: Design, site: PinSite) -> tuple[list[tuple[int, tuple]], list[tuple[object, bool, int]]]:
    """`site_copper` split into (layer, rectangle) of the pin's own shapes, which
    `pin_reservations` hands to the batch without building their polygons, and the rest."""
    rects = pin_rects(design, site.pin)
    if not rects:
        return [], list(site_copper(design, site))
    if site.via is None and site.stub is None and not site.stubs:
        return rects, []
    return rects, list(site_copper(design, site)[len(rects):])


WIDE_TOL = 0.001  # um: the checkers' tolerance on a width (`check.TOL`)


def pin_wide_parts(design: Design, pin: Pin) -> list[tuple[int, object, float]]:
    """(layer, polygon, row width) of the parts of a pin's merged shapes on each layer that
    are as wide as a row of its spacing table asks more for (`tech.wide_part`), where no
    one shape is: two 0.08 um bars side by side, 0.02 um apart in x, overlapping by 0.1 um
    in y (a cell pin of ISPD 2018, net341's on ispd18_test1) are 0.1 um wide there, which
    the checkers hold to 0.1 um from other nets' copper, though each bar alone needs only
    0.06 um. `pin_reservations` keeps other nets' wires and vias that far from it."""
    tech = Tech.of(design)
    by_layer: dict[int, list] = {}
    for ln, r in pin.shapes:
        by_layer.setdefault(design.layer_index(ln), []).append(r)
    out = []
    for lay, rects in sorted(by_layer.items()):
        t = tech.layers[lay].table
        if len(rects) < 2 or t is None:
            continue
        x0, y0 = min(r[0] for r in rects), min(r[1] for r in rects)
        x1, y1 = max(r[2] for r in rects), max(r[3] for r in rects)
        union = None
        for wi, row in zip(t.widths, t.spacings):
            if wi <= 0 or max(row) <= tech.layers[lay].spacing:
                continue
            if min(x1 - x0, y1 - y0) < wi - 2 * WIDE_TOL:
                break  # (nor any wider row)
            if union is None:
                union = shapely.get_parts(merge([box(*r) for r in rects]))
            # a part inside one shape whose own width holds it to the row is kept by that shape
            held = [r for r in rects if tech.spacing(lay, rect_width(r)) >= max(row)]
            for gm in shapely.get_parts(wide_part(union, wi, WIDE_TOL)):
                if gm.is_empty or gm.area <= 0:
                    continue
                b = gm.bounds
                if not any(r[0] - 1e-9 <= b[0] and r[1] - 1e-9 <= b[1] and b[2] <= r[2] + 1e-9 and b[3] <= r[3] + 1e-9
                           for r in held):
                    out.append((lay, gm, wi))
    return out


def pin_reservation(design: Design, grid: GridGeometry, sites: list[PinSite], fast: bool = True):
    """(flat node indices, flat move-start indices, move bits k) of everything too close to
    the copper of one net's pins (`sites`) for another net's wires or vias: nodes and
    planar moves by the wire rules of the pin's layer, via sites by the via metal on it
    (and, around an access via, by the cut spacing), and with an end-of-line rule whatever
    overlaps the pin's fronts (`pin_fronts`) or puts a via front over the pin. With `fast`, the rectangles (nearly
    all pin copper) go through `raster.near_rects` together, in the frame `near` uses:
    the same indices (`fast=False`: every piece through `near`, the reference)."""
    return pin_reservations(design, grid, [sites], fast)[0]


def pin_reservations(design: Design, grid: GridGeometry, nets: list[list[PinSite]], fast: bool = True) -> list:
    """`pin_reservation` of every net of `nets` (a list of each net's sites), computed
    together: one kernel call per (layer, clearance, spacing) for all their rectangles."""
    tech = Tech.of(design)
    metal_sites = via_keepouts(tech)
    _, R, C = grid.shape
    RC = R * C
    N = len(nets)
    nodes: list[list] = [[] for _ in range(N)]
    mflat: list[list] = [[] for _ in range(N)]
    mbits: list[list] = [[] for _ in range(N)]

    def add_sites(n, j, v):
        mflat[n].extend([j * RC + v, (j + 1) * RC + v])
        mbits[n].extend([np.full(len(v), UP), np.full(len(v), DOWN)])

    groups: dict[tuple, tuple[list, list]] = {}
    front_groups: dict[int, tuple[list, list]] = {}  # layer -> (fronts, nets): batched like the rects
    inside = None  # _ForeignPinInteriors, made when a pin has end-of-line fronts
    for n, sites in enumerate(nets):
        for site in sites:
            near_cut = access_cut_sites(tech, grid, site)
            if near_cut is not None:
                lay, vr, vc = near_cut
                add_sites(n, lay, vr * C + vc)
            if fast:
                rects, others = _rect_copper(design, site)
            else:
                rects, others = [], list(site_copper(design, site))
            for lay, r in rects:
                if not (r[2] > r[0] and r[3] > r[1]):  # (not a rectangle: through `near`)
                    others.append((box(*r), False, lay))
                    continue
                width = rect_width(r)
                g = groups.setdefault((lay, tech.clear_centre(lay, width), tech.spacing(lay, width)), ([], []))
                g[0].append(r)
                g[1].append(n)
            widths: dict[int, float] = {}  # index in `others` -> the width its copper is held to
            for lay, gm, wi in pin_wide_parts(design, site.pin):
                widths[len(others)] = wi
                others.append((gm, False, lay))
            for lay, f in pin_fronts(design, site):
                if fast and f[2] > f[0] and f[3] > f[1]:
                    g = front_groups.setdefault(lay, ([], []))
                    g[0].append(f)
                    g[1].append(n)
                else:
                    others.append((box(*f), None, lay))
            for k_other, (gm, cl, lay) in enumerate(others):
                vias = metal_sites[lay]  # vias with metal on this layer
                if cl is None:  # an end-of-line front of the pin: no foreign copper overlaps it
                    vias = [v for v in vias if not v[2]]  # (fronts of vias need no test against fronts)
                    clr, want = tech.layers[lay].half + EOL_SHRINK, [(rect, EOL_SHRINK) for _, rect, _ in vias]
                else:
                    if cl:  # a centreline (stub, point pin): keeps a wire's clearances
                        clr, metal = tech.centre_to_centre(lay), tech.clear_centre(lay)
                    else:  # copper (a pin shape) as wide as its shorter side, or a wide part
                        width = widths.get(k_other) or rect_width(gm.bounds)
                        clr, metal = tech.clear_centre(lay, width), tech.spacing(lay, width)
                    # a via front against a centreline: its copper reaches half a width out
                    reach = tech.layers[lay].half if cl else 0.0
                    want = [(rect, keepout_clearance(front, metal) + (reach if front else 0.0))
                            for _, rect, front in vias]
                got = near(gm, grid, clr, want, octagon=tech.layers[lay].half)
                rr, cc = got.nodes
                mr, mc, mk = got.moves
                if cl is None:  # inside another net's pin, that net's wire adds no copper to the front
                    if inside is None:
                        inside = _ForeignPinInteriors(design, grid, nets)
                    keep = ~inside.nodes(lay, rr, cc, n)
                    rr, cc = rr[keep], cc[keep]
                    keep = ~(inside.nodes(lay, mr, mc, n)
                             & inside.nodes(lay, mr + DIRS[mk, 0], mc + DIRS[mk, 1], n, same_as=(mr, mc)))
                    mr, mc, mk = mr[keep], mc[keep], mk[keep]
                nodes[n].append(lay * RC + rr * C + cc)
                mflat[n].append(lay * RC + mr * C + mc)
                mbits[n].append(mk)
                for (j, _, front), (vr, vc) in zip(vias, got.squares):
                    if (front or cl is None) and len(vr):
                        if inside is None:
                            inside = _ForeignPinInteriors(design, grid, nets)
                        if front:  # a via whose line ends another net's pin covers has no front
                            keep = ~inside.via_covered(lay, j, vr, vc, n)
                        else:  # a via inside another net's pin adds no copper to the pin's front
                            keep = ~inside.via_inside(lay, j, vr, vc, n)
                        vr, vc = vr[keep], vc[keep]
                    add_sites(n, j, vr * C + vc)
    for (lay, clr, metal), (rects, owner) in groups.items():
        owner = np.array(owner, dtype=np.int64)
        items = local_items(np.array(rects, dtype=float), np.full(len(rects), lay), grid)
        got_n, got_m, got_s = near_rects(items, grid, clr, [(j, rect, metal) for j, rect, front in metal_sites[lay]
                                                            if not front], octagon=tech.layers[lay].half)
        fronts = [(j, rect, EOL_SHRINK) for j, rect, front in metal_sites[lay] if front]
        if fronts:  # via sites banned by their metal's fronts, but not where another net's pin covers its line ends
            if inside is None:
                inside = _ForeignPinInteriors(design, grid, nets)
            got_f = near_rects(items, grid, clr, fronts, octagon=tech.layers[lay].half)[2]
            keep = np.ones(len(got_f), dtype=bool)
            for jj in np.unique(got_f[:, 1]).tolist():
                at = np.flatnonzero(got_f[:, 1] == jj)
                for net_n, sub in _by_net(owner[got_f[at, 0]], at):
                    keep[sub] = ~inside.via_covered(lay, jj, got_f[sub, 2], got_f[sub, 3], net_n)
            got_s = np.concatenate([got_s, got_f[keep]])
        flat = got_n[:, 1] * RC + got_n[:, 2] * C + got_n[:, 3]
        for n, part in _by_net(owner[got_n[:, 0]], flat):
            nodes[n].append(part)
        _, ml, mr, mc, mk = got_m.T
        er, ec = mr + DIRS[mk, 0], mc + DIRS[mk, 1]
        code = np.concatenate([(ml * RC + mr * C + mc) * 16 + mk, (ml * RC + er * C + ec) * 16 + mk + 4])
        for n, part in _by_net(np.concatenate([owner[got_m[:, 0]]] * 2), code):
            mflat[n].append(part // 16)
            mbits[n].append(part % 16)
        code = got_s[:, 1] * RC + got_s[:, 2] * C + got_s[:, 3]
        for n, part in _by_net(owner[got_s[:, 0]], code):
            j, v = part // RC, part % RC
            for jj in np.unique(j).tolist():
                add_sites(n, jj, v[j == jj])
    for lay, (fronts, owner) in front_groups.items():  # what overlaps a front, as `near` finds it
        owner = np.array(owner, dtype=np.int64)
        if inside is None:
            inside = _ForeignPinInteriors(design, grid, nets)
        half = tech.layers[lay].half
        items = local_items(np.array(fronts, dtype=float), np.full(len(fronts), lay), grid)
        got_n, got_m, got_s = near_rects(items, grid, half + EOL_SHRINK,
                                         [(j, rect, EOL_SHRINK) for j, rect, front in metal_sites[lay] if not front],
                                         octagon=half)
        # inside another net's pin, that net's wire or via adds no copper to the front
        for n, at in _by_net(owner[got_n[:, 0]], np.arange(len(got_n))):
            rr, cc = got_n[at, 2], got_n[at, 3]
            keep = ~inside.nodes(lay, rr, cc, n)
            nodes[n].append(lay * RC + rr[keep] * C + cc[keep])
        for n, at in _by_net(owner[got_m[:, 0]], np.arange(len(got_m))):
            mr, mc, mk = got_m[at, 2], got_m[at, 3], got_m[at, 4]
            er, ec = mr + DIRS[mk, 0], mc + DIRS[mk, 1]
            keep = ~(inside.nodes(lay, mr, mc, n) & inside.nodes(lay, er, ec, n, same_as=(mr, mc)))
            mflat[n] += [lay * RC + mr[keep] * C + mc[keep], lay * RC + er[keep] * C + ec[keep]]
            mbits[n] += [mk[keep], mk[keep] + 4]
        for n, at in _by_net(owner[got_s[:, 0]], np.arange(len(got_s))):
            pair = got_s[at, 1]
            for jj in np.unique(pair).tolist():
                sub = at[pair == jj]
                vr, vc = got_s[sub, 2], got_s[sub, 3]
                keep = ~inside.via_inside(lay, jj, vr, vc, n)
                add_sites(n, jj, vr[keep] * C + vc[keep])
    out = []
    for n in range(N):
        node_idx = np.unique(np.concatenate(nodes[n])) if nodes[n] else np.zeros(0, np.int64)
        if not mflat[n]:
            out.append((node_idx, np.zeros(0, np.int64), np.zeros(0, np.int64)))
        else:
            out.append((node_idx, np.concatenate(mflat[n]).astype(np.int64),
                        np.concatenate(mbits[n]).astype(np.int64)))
    return out


def _by_net(net: np.ndarray, values: np.ndarray):
    """(net, its values) for each net present, nets ascending."""
    if not len(net):
        return
    order = np.argsort(net, kind="stable")
    net, values = net[order], values[order]
    cut = np.nonzero(np.diff(net))[0] + 1
    for part_net, part in zip(net[np.concatenate([[0], cut])].tolist(), np.split(values, cut)):
        yield part_net, part
