"""Sequential net routing on the grid: the only module that changes the grid.

For each net in order, a tree grows from its first pin: every next pin (the one nearest
the tree) is joined by one search from all nodes already on the tree. Once the net is
done, its copper becomes an obstacle for every later net (grid-exact halo stencils from
`raster`). Pins are reserved from the start: the nodes and moves near a net's pin copper
are blocked for every other net, and unblocked only while their own net routes.

Blocking has three sources, kept apart so that a net can see its own pins as free:
  * hard: obstacles, the die edge, and routed copper of earlier nets (never undone);
  * pin halos, owned by the net whose pins cause them: `_owner[node]` is 0 (none),
    i + 1 (only net i) or -1 (several nets); likewise `_forb_owner` for forbidden moves,
    with each net's own bits kept (`_shared_forb`) where several nets forbid moves at a node.
The searcher's arrays are always hard | pin halos; while net i routes, what net i's pins
alone block is set back to its hard state (a node blocked by two nets' pins stays blocked:
a wire there would be too close to the other net's pin).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
import shapely
from shapely.geometry import LineString, Point, box

from .grid import DIRS, DOWN, UP, GridGeometry
from .model import Design, Net, Pin
from .halo import stamp_path
from .halo import warmup as halo_warmup
from .raster import Stencils, near, rasterise, via_defs_by_pair
from .result import NetResult, RoutingResult, Via, Wire
from .search import ALGORITHMS, Searcher, warmup

ORDERS = ("hpwl", "-hpwl", "name", "file", "pins")
SQRT2 = math.sqrt(2.0)


@dataclass
class _PinSite:
    """Where a pin meets the grid: its entry nodes, and its copper for the halo."""

    pin: Pin
    layer: int
    nodes: np.ndarray  # (n, 3) layer/row/col entry nodes (a rect pin: every node inside)
    stub: tuple[tuple[float, float], tuple[float, float]] | None  # point pin -> its node
    problem: str | None = None


def _hpwl(net: Net) -> float:
    xs = [c for p in net.pins for c in ((p.rect[0], p.rect[2]) if p.rect else (p.at[0],))]
    ys = [c for p in net.pins for c in ((p.rect[1], p.rect[3]) if p.rect else (p.at[1],))]
    return (max(xs) - min(xs)) + (max(ys) - min(ys))


def net_order(design: Design, order: str = "hpwl") -> list[int]:
    """Indices of design.nets in routing order.

    hpwl: ascending half-perimeter (short nets first), ties by name; -hpwl: descending;
    name: by name; file: as written; pins: fewer pins first, then hpwl, then name.
    """
    nets = design.nets
    idx = list(range(len(nets)))
    if order == "hpwl":
        return sorted(idx, key=lambda i: (_hpwl(nets[i]), nets[i].name))
    if order == "-hpwl":
        return sorted(idx, key=lambda i: (-_hpwl(nets[i]), nets[i].name))
    if order == "name":
        return sorted(idx, key=lambda i: nets[i].name)
    if order == "file":
        return idx
    if order == "pins":
        return sorted(idx, key=lambda i: (len(nets[i].pins), _hpwl(nets[i]), nets[i].name))
    raise ValueError(f"order must be one of {', '.join(ORDERS)}, got {order!r}")


def _octile(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = np.abs(a - b)
    lo = np.minimum(d[..., 0], d[..., 1])
    hi = np.maximum(d[..., 0], d[..., 1])
    return (hi - lo) + lo * SQRT2


def _nearest(points: np.ndarray, targets: np.ndarray) -> tuple[float, int]:
    """(octile distance, index into points) of the point nearest to any target, (row, col)
    pairs; in chunks, so that two large pads never build a huge distance matrix."""
    best, where = math.inf, 0
    step = max(1, 1_000_000 // max(len(targets), 1))
    for i0 in range(0, len(points), step):
        d = _octile(points[i0:i0 + step, None, :], targets[None, :, :]).min(axis=1)
        k = int(np.argmin(d))
        if d[k] < best:
            best, where = float(d[k]), i0 + k
    return best, where


def _mst_length(points: list[np.ndarray]) -> float:
    """Octile minimum spanning tree over node sets, grid units. The distance of two sets is
    that of their bounding boxes: exact for full rectangles, and never more than the true
    closest pair, so the result stays a lower bound for two-pin nets."""
    n = len(points)
    if n < 2:
        return 0.0
    lo = np.array([p.min(axis=0) for p in points])
    hi = np.array([p.max(axis=0) for p in points])
    dist = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1, n):
            gap = np.maximum(0, np.maximum(lo[j] - hi[i], lo[i] - hi[j]))
            dist[i, j] = dist[j, i] = _octile(gap, np.zeros(2))
    inside = {0}
    total = 0.0
    while len(inside) < n:
        best = min((dist[i, j], j) for i in inside for j in range(n) if j not in inside)
        total += best[0]
        inside.add(best[1])
    return total


class _StubClearance:
    """What a pin stub must keep clear of, per layer: obstacles, other nets' pins and the
    stubs already chosen for other nets (the same spacing rule as everywhere)."""

    TOL = 1e-6

    def __init__(self, design: Design) -> None:
        w, s = design.rules.wire_width, design.rules.spacing
        self.reach = w + s  # the largest clearance below
        names = [layer.name for layer in design.layers]
        self.geoms: list[list] = [[] for _ in names]
        self.clr: list[list[float]] = [[] for _ in names]
        self.owner: list[list[int]] = [[] for _ in names]  # -1: an obstacle
        for o in design.obstacles:
            for li in (range(len(names)) if o.layer is None else [names.index(o.layer)]):
                self._add(li, o.polygon, s + w / 2.0, -1)
        for i, net in enumerate(design.nets):
            for pin in net.pins:
                li = names.index(pin.layer)
                if pin.rect is not None:
                    self._add(li, box(*pin.rect), s + w / 2.0, i)
                else:
                    self._add(li, Point(*pin.at), w + s, i)
        self.trees = [shapely.STRtree(g) for g in self.geoms]
        # stubs chosen so far, hashed by cells of `cell` um so a check looks only nearby
        self.cell = 4.0 * design.grid.pitch + self.reach
        self.stubs: dict[tuple[int, int, int], list[tuple[LineString, int]]] = {}
        self.w_s = w + s

    def _cells(self, layer: int, geom, margin: float):
        x0, y0, x1, y1 = geom.bounds
        c = self.cell
        for ix in range(int(np.floor((x0 - margin) / c)), int(np.floor((x1 + margin) / c)) + 1):
            for iy in range(int(np.floor((y0 - margin) / c)), int(np.floor((y1 + margin) / c)) + 1):
                yield (layer, ix, iy)

    def _add(self, layer: int, geom, clearance: float, owner: int) -> None:
        self.geoms[layer].append(geom)
        self.clr[layer].append(clearance)
        self.owner[layer].append(owner)

    def clear(self, layer: int, stub, net: int) -> bool:
        """Whether a stub (centreline) of `net` on `layer` keeps its spacing."""
        for k in self.trees[layer].query(stub, predicate="dwithin", distance=self.reach):
            if self.owner[layer][k] != net and \
                    shapely.distance(stub, self.geoms[layer][k]) < self.clr[layer][k] - self.TOL:
                return False
        return all(owner == net or shapely.distance(stub, other) >= self.w_s - self.TOL
                   for key in self._cells(layer, stub, self.reach)
                   for other, owner in self.stubs.get(key, ()))

    def add_stub(self, layer: int, stub, net: int) -> None:
        for key in self._cells(layer, stub, 0.0):
            self.stubs.setdefault(key, []).append((stub, net))


class Router:
    """Routes one design; `route()` is the public entry point."""

    def __init__(self, design: Design, *, algorithm: str = "era", order: str = "hpwl",
                 corner_cutting: bool = False) -> None:
        if algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm must be one of {', '.join(sorted(ALGORITHMS))}, got {algorithm!r}")
        self.design = design
        self.algorithm = algorithm
        self.order = order
        self.order_idx = net_order(design, order)
        self.timings: dict[str, float] = {}

        t0 = time.perf_counter()
        self.grid = GridGeometry.of(design)
        raster = rasterise(design, self.grid)
        self.hard_blocked = raster.blocked
        self.hard_forb = raster.forbidden
        L, R, C = self.grid.shape
        self.shape = (L, R, C)
        self.via_pairs = via_defs_by_pair(design)
        w, s = design.rules.wire_width, design.rules.spacing
        self.stencils = Stencils.build(self.grid.pitch, w, s,
                                       [v.size if v is not None else w for v in self.via_pairs])
        self.searcher = Searcher(self.hard_blocked.copy(), corner_cutting=corner_cutting,
                                 via_cost=design.rules.via_cost,
                                 forbidden_moves=self.hard_forb.copy())
        self._owner = np.zeros(self.shape, dtype=np.int32)
        self._forb_owner = np.zeros(self.shape, dtype=np.int32)
        self._pin_forb = np.zeros(self.shape, dtype=np.uint16)
        self._shared_forb: dict[int, dict[int, int]] = {}  # node -> {net: its pin-halo bits}
        self._foreign = _StubClearance(design)
        self.sites: list[list[_PinSite]] = [[self._site(i, p) for p in net.pins]
                                            for i, net in enumerate(design.nets)]
        self._halo_nodes: list[np.ndarray] = []
        self._halo_forb: list[np.ndarray] = []
        for i, sites in enumerate(self.sites):
            self._reserve(i, sites)
        self.timings["rasterise"] = time.perf_counter() - t0

    # pins --------------------------------------------------------------------------------
    def _site(self, net: int, pin: Pin) -> _PinSite:
        """Entry nodes of a pin: the free nodes inside a rect pin; for a point pin (or a rect
        holding no free node) the nearest free node whose straight stub keeps clear of
        obstacles and of other nets' pins and stubs."""
        d, g = self.design, self.grid
        layer = d.layer_index(pin.layer)
        if pin.rect is not None:
            r0, r1, c0, c1 = g.index_window(*pin.rect)
            rr, cc = np.mgrid[r0:r1, c0:c1]
            rr, cc = rr.ravel(), cc.ravel()
            free = ~self.hard_blocked[layer, rr, cc]
            if free.any():
                nodes = np.stack([np.full(free.sum(), layer), rr[free], cc[free]], axis=1)
                return _PinSite(pin, layer, nodes.astype(np.int64), None)
        x, y = pin.centre
        r, c = g.nearest(x, y)
        reach = 3
        rr, cc = np.mgrid[max(r - reach, 0):min(r + reach + 1, g.rows),
                          max(c - reach, 0):min(c + reach + 1, g.cols)]
        rr, cc = rr.ravel(), cc.ravel()
        free = ~self.hard_blocked[layer, rr, cc]
        rr, cc = rr[free], cc[free]
        xs, ys = g.xy(rr, cc)
        if pin.rect is not None:  # a rect too small for a node: the stub leaves its edge
            px = np.clip(xs, pin.rect[0], pin.rect[2])
            py = np.clip(ys, pin.rect[1], pin.rect[3])
        else:
            px, py = np.full(len(xs), x), np.full(len(ys), y)
        order = np.lexsort((cc, rr, np.hypot(xs - px, ys - py)))  # nearest first, ties by row/col
        for k in order:
            rr_k, cc_k = int(rr[k]), int(cc[k])
            nx, ny = float(xs[k]), float(ys[k])
            x, y = float(px[k]), float(py[k])
            stub = LineString([(x, y), (nx, ny)]) if (nx, ny) != (x, y) else Point(x, y)
            if self._foreign.clear(layer, stub, net):
                s = None if (nx, ny) == (x, y) else ((x, y), (nx, ny))
                if s is not None:
                    self._foreign.add_stub(layer, stub, net)
                return _PinSite(pin, layer, np.array([[layer, rr_k, cc_k]], dtype=np.int64), s)
        cx, cy = pin.centre
        return _PinSite(pin, layer, np.zeros((0, 3), dtype=np.int64), None,
                        f"pin {pin.path} at ({cx:g}, {cy:g}) has no free grid node within "
                        f"{reach} pitches that a stub can reach clear of obstacles and "
                        f"other nets' pins")

    def _pin_copper(self, site: _PinSite):
        """(geometry, is_centreline) of a pin's copper on its layer."""
        pin = site.pin
        if pin.rect is not None and site.stub is None and len(site.nodes):
            return box(*pin.rect), False
        if site.stub is not None:
            return LineString(site.stub), True
        return Point(*pin.centre), True

    def _reserve(self, i: int, sites: list[_PinSite]) -> None:
        """Block, for every net but i, what is too close to net i's pin copper."""
        d, g = self.design, self.grid
        w, s = d.rules.wire_width, d.rules.spacing
        L, R, C = self.shape
        RC = R * C
        nodes, mflat, mbits = [], [], []
        for site in sites:
            geom, centreline = self._pin_copper(site)
            if site.pin.rect is not None and site.stub is not None:
                # a rect pin without a node inside: its box is copper too, joined by the stub
                geoms = [(box(*site.pin.rect), False), (geom, True)]
            else:
                geoms = [(geom, centreline)]
            lay = site.layer
            pairs = [j for j in (lay - 1, lay)  # vias with metal on this layer
                     if 0 <= j < L - 1 and self.via_pairs[j] is not None]
            for gm, cl in geoms:
                clr = w + s if cl else s + w / 2.0
                got = near(gm, g, clr, [(self.via_pairs[j].size / 2.0, s + w / 2.0 if cl else s)
                                        for j in pairs])
                rr, cc = got.nodes
                nodes.append(lay * RC + rr * C + cc)
                mr, mc, mk = got.moves
                mflat.append(lay * RC + mr * C + mc)
                mbits.append(mk)
                for j, (vr, vc) in zip(pairs, got.squares):
                    v = vr * C + vc
                    mflat += [j * RC + v, (j + 1) * RC + v]
                    mbits += [np.full(len(v), UP), np.full(len(v), DOWN)]
        node_idx = np.unique(np.concatenate(nodes)) if nodes else np.zeros(0, np.int64)
        own = self._owner.reshape(-1)
        cur = own[node_idx]
        own[node_idx] = np.where((cur == 0) | (cur == i + 1), i + 1, -1)
        self.searcher.blocked[np.unravel_index(node_idx, self.shape)] = True
        self._halo_nodes.append(node_idx)

        if mflat:
            flat = np.concatenate(mflat).astype(np.int64)
            uf, inv = np.unique(flat, return_inverse=True)
            mine = np.zeros(len(uf), dtype=np.uint16)  # net i's bits per node
            np.bitwise_or.at(mine, inv, (np.uint16(1) << np.concatenate(mbits).astype(np.uint16)).astype(np.uint16))
            pf = self._pin_forb.reshape(-1)
            fo = self._forb_owner.reshape(-1)
            cur = fo[uf]
            shared = (cur != 0) & (cur != i + 1)
            for n, b, c in zip(uf[shared].tolist(), mine[shared].tolist(), cur[shared].tolist()):
                per_net = self._shared_forb.setdefault(n, {})
                if c > 0:  # the node's single owner so far: its bits are all of pf there
                    per_net[c - 1] = int(pf[n])
                per_net[i] = per_net.get(i, 0) | b
            fo[uf] = np.where(shared, -1, i + 1)
            pf[uf] |= mine
            ix = np.unravel_index(uf, self.shape)
            self.searcher.forbidden[ix] |= pf[uf]
            self._halo_forb.append(uf)
        else:
            self._halo_forb.append(np.zeros(0, np.int64))

    def _release(self, i: int, on: bool) -> None:
        """Unblock (on=True) or re-block what only net i's own pins block."""
        nodes = self._halo_nodes[i]
        mine = nodes[self._owner.reshape(-1)[nodes] == i + 1]
        ix = np.unravel_index(mine, self.shape)
        self.searcher.blocked[ix] = self.hard_blocked[ix] if on else True
        forb = self._halo_forb[i]
        owner = self._forb_owner.reshape(-1)[forb]
        mine = forb[owner == i + 1]
        ix = np.unravel_index(mine, self.shape)
        self.searcher.forbidden[ix] = self.hard_forb[ix] if on else (self.hard_forb[ix] | self._pin_forb[ix])
        # moves at nodes near several nets' pins: net i may take those that only its own forbid
        for n in forb[owner == -1].tolist():
            others = self._pin_forb.reshape(-1)[n]
            if on:
                others = 0
                for j, b in self._shared_forb[n].items():
                    if j != i:
                        others |= b
            at = np.unravel_index(n, self.shape)
            self.searcher.forbidden[at] = self.hard_forb[at] | others

    def _commit(self, paths: list[np.ndarray]) -> None:
        """Make a routed net's copper an obstacle for all later nets."""
        for path in paths:  # into the hard state and the searcher's grid alike
            stamp_path(path, self.stencils, self.hard_blocked, self.hard_forb,
                       self.searcher.blocked, self.searcher.forbidden)

    # routing -----------------------------------------------------------------------------
    def route_net(self, i: int) -> NetResult:
        net = self.design.nets[i]
        sites = self.sites[i]
        t0 = time.perf_counter()
        res = NetResult(name=net.name, status="failed", pins=len(net.pins))
        pts = [site.nodes[:, 1:] for site in sites if len(site.nodes)]
        res.lower_bound = _mst_length(pts) * self.grid.pitch if len(pts) == len(sites) else 0.0
        bad = [site.problem for site in sites if site.problem]
        if bad:
            res.reason = bad[0]
            res.time_s = time.perf_counter() - t0
            return res

        self._release(i, True)
        try:
            paths, expanded, reason = self._grow_tree(net, sites)
        finally:
            self._release(i, False)
        res.expanded = expanded
        if reason is None:
            self._commit(paths)
            self._fill_geometry(res, sites, paths)
            res.status = "routed"
        else:
            res.reason = reason
        res.time_s = time.perf_counter() - t0
        return res

    def _free(self, nodes: np.ndarray) -> np.ndarray:
        return nodes[~self.searcher.blocked[nodes[:, 0], nodes[:, 1], nodes[:, 2]]]

    def _grow_tree(self, net: Net, sites: list[_PinSite]):
        entries = [self._free(site.nodes) for site in sites]
        for site, free in zip(sites, entries):
            if len(free) == 0:
                return [], 0, (f"pin {site.pin.path} is too close to another net's pin or wire: "
                               f"none of its grid nodes can take a wire")
        tree = entries[0]
        done = [False] * len(sites)
        done[0] = True
        paths: list[np.ndarray] = []
        expanded = 0
        for _ in range(len(sites) - 1):
            # the next pin: nearest (octile, layer ignored) to any node of the tree
            best = None
            for j in range(len(sites)):
                if done[j]:
                    continue
                d, a = _nearest(entries[j][:, 1:], tree[:, 1:])
                key = (d, j)
                if best is None or key < best[0]:
                    best = (key, j, a)
            _, j, a = best
            goal = entries[j][a]
            path = self.searcher.find(tree, goal, algorithm=self.algorithm)
            expanded += path.expanded
            if not path.found:
                return paths, expanded, (f"no path from the routed part of the net to pin "
                                         f"{sites[j].pin.path} (every way is blocked by obstacles, "
                                         f"other nets' pins or wires)")
            done[j] = True
            paths.append(path.cells)
            tree = np.concatenate([tree, path.cells, entries[j]])
        return paths, expanded, None

    def _fill_geometry(self, res: NetResult, sites: list[_PinSite], paths: list[np.ndarray]) -> None:
        g = self.grid
        layers = self.design.layers
        for site in sites:
            if site.stub is not None:
                res.wires.append(Wire(layers[site.layer].name, site.stub, stub=True))
        for path in paths:
            if len(path) < 2:
                continue
            start = 0
            for k in range(1, len(path) + 1):
                if k == len(path) or path[k, 0] != path[start, 0]:
                    run = path[start:k]
                    if len(run) >= 2:
                        pts = _merge_collinear(run[:, 1:])
                        xs, ys = g.xy(pts[:, 0], pts[:, 1])
                        res.wires.append(Wire(layers[int(run[0, 0])].name,
                                              tuple((float(x), float(y)) for x, y in zip(xs, ys))))
                        b45, b90 = _bends(run[:, 1:])
                        res.bends45 += b45
                        res.bends90 += b90
                    if k < len(path):
                        lo = min(int(path[k - 1, 0]), int(path[k, 0]))
                        x, y = g.xy(path[k, 1], path[k, 2])
                        res.vias.append(Via(lo, float(x), float(y)))
                    start = k
        res.length = sum(wire.length for wire in res.wires)


def _merge_collinear(rc: np.ndarray) -> np.ndarray:
    """Drop interior points where the direction does not change."""
    if len(rc) <= 2:
        return rc
    d = np.diff(rc, axis=0)
    turn = np.any(d[1:] != d[:-1], axis=1)
    keep = np.concatenate([[True], turn, [True]])
    return rc[keep]


def _bends(rc: np.ndarray) -> tuple[int, int]:
    """(45-degree, 90-degree-or-sharper) direction changes along a planar run."""
    if len(rc) < 3:
        return 0, 0
    d = np.diff(rc, axis=0)
    ang = np.arctan2(d[:, 0], d[:, 1])
    turn = np.abs((np.diff(ang) + np.pi) % (2 * np.pi) - np.pi)
    b45 = int(np.count_nonzero(np.isclose(turn, np.pi / 4)))
    b90 = int(np.count_nonzero(turn > np.pi / 4 + 1e-9))
    return b45, b90


def route(design: Design, *, algorithm: str = "era", order: str = "hpwl", corner_cutting: bool = False,
          progress: Callable[[int, int, NetResult], None] | None = None) -> RoutingResult:
    """Route every net of `design`; failed nets are reported, not raised.

    progress(done, total, net_result) is called after each net (the CLI's progress bar).
    """
    warmup()  # load the compiled kernels now, so the first net's time is its own
    halo_warmup()
    router = Router(design, algorithm=algorithm, order=order, corner_cutting=corner_cutting)
    t0 = time.perf_counter()
    results = []
    total = len(router.order_idx)
    for n, i in enumerate(router.order_idx):
        r = router.route_net(i)
        results.append(r)
        if progress is not None:
            progress(n + 1, total, r)
    router.timings["route"] = time.perf_counter() - t0
    return RoutingResult(design=design, nets=results, algorithm=algorithm, order=order,
                         timings=dict(router.timings))
