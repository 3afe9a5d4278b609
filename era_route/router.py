"""Sequential net routing on the grid: the module that owns the grid and changes it.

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

Routed copper is kept so that it can be taken out again (rip-up and reroute, see
docs/algorithm.md): `base_*` is the rasterised design alone, `hard_*` = base | the stamps
of the routed nets, and every routed net is registered in the tiles (TILE x TILE nodes)
its halo touches. Removing a net resets the finer tiles (FINE_TILE) within its halo to the
base state and re-stamps there the routed nets registered in its tiles: exact (stamps are
ORs, so the state is a function of the set of routed nets), and proportional to the
length of the nets' paths near it, not to the grid.

The router is split by job: `era_route.pins` finds where each pin meets the grid and what
its copper reserves; this module owns the grid (reservations, commit / uncommit, the tile
index, tree growth); `era_route.diagnose` says why a net fails and `era_route.ripup` rips
up and reroutes, both through the Router's state; `era_route.wires` turns grid paths into
the result's geometry. Every rule comes from the per-layer technology (`era_route.tech`).
"""

from __future__ import annotations

import dataclasses
import math
import random
import time
from typing import Callable

import numpy as np

from .grid import DIRS, DOWN, UP, GridGeometry
from .model import Design, Net
from .halo import reach as halo_reach
from .floodk import escaping
from .halo import stamp_checked_path, stamp_path
from .halo import warmup as halo_warmup
from .merged import WideCopper
from .minarea import min_area_stubs, path_vias, short_vias
from .pins import (PinSite, StubClearance, access_cut_sites, access_via, pin_reservation, pin_reservations,
                   pin_site, used_sites)
from .raster import Stencils, rasterise
from .tech import Tech, check_vias
from . import diagnose
from . import repair as repair_mod
from . import ripup as ripup_mod
from .result import NetResult, RepairSummary, RipupSummary, RoutingResult
from .viashape import reshape_vias
from .wires import fill_geometry
from .components import Components
from .resources import check_grid_size
from .search import ALGORITHMS, MoveCosts, Path, Searcher, warmup

ORDERS = ("hpwl", "-hpwl", "name", "file", "pins", "constrained", "random")
WITH_WIRES, WITHOUT_WIRES = ", other nets' pins or wires", " or other nets' pins"
TILE = 32  # nodes per side of the tiles that index routed nets (rip-up, blockers)
FINE_TILE = 8  # nodes per side of the tiles `_uncommit` resets and re-stamps (at least the halo's reach)
CONSTRAINED_RADIUS = 3  # nodes: the window around a pin whose free nodes "constrained" counts
# bounded searches: the window around the tree and the next pin grows by these margins
# (nodes: at least the first number, at least the second times the window's span), then
# the search takes the whole grid
WINDOW_MARGINS = ((8, 0.5), (32, 2.0), (128, 8.0))
_UP_BIT, _DOWN_BIT = np.uint16(1 << UP), np.uint16(1 << DOWN)
# rip-up may expand at most RIPUP_EFFORT times the nodes of the first pass (which is at
# least RIPUP_FLOOR a net): the default run stops by itself, in time proportional to it
RIPUP_EFFORT = 10.0
RIPUP_FLOOR = ripup_mod.RIPUP_FLOOR
# and each failed net's trials at most RIPUP_NET_EFFORT times the work of the nets involved
# (era_route.ripup), searched in windows only (no whole-grid search)
RIPUP_NET_EFFORT = 4.0
# then rule repair (`era_route.repair`) at most REPAIR_EFFORT times the first pass's nodes
REPAIR_EFFORT = 1.0
POCKET = 1024  # nodes: a pin whose free space beyond it ends within this is walled in
ACCESS_ROUNDS = 3  # rounds of access vias: a round's vias may wall in the pins beside them
ACCESS_NEAR = 4  # halo reaches (`halo.reach`) around a new access via where pins are looked at again
MAX_CUT_RETRIES = 8  # searches again after a path's own vias broke their cut spacing
RULE_RETRIES = 3  # trees grown again without what broke minimum area or merged-width spacing
# each retry may expand RETRY_EFFORT times what the net's trees took so far (at least
# RETRY_FLOOR), within its windows: a retry that has no way fails without flooding the grid
RETRY_EFFORT, RETRY_FLOOR = 4, 65536
SQRT2 = math.sqrt(2.0)


def move_costs(tech: Tech) -> MoveCosts | None:
    """The weighted search's move multipliers where some layer has a `wrong_way_cost` (a
    move across its preferred direction costs that many times its length; every other move
    its length, a via the design's via cost), else None (unit costs: ERA*)."""
    if not any(ly.wrong_way_cost for ly in tech.layers):
        return None
    planar = []
    for ly in tech.layers:
        w = ly.wrong_way_cost or 1
        planar.append((1, w, 1) if ly.direction == "horizontal" else (w, 1, 1) if ly.direction == "vertical"
                      else (1, 1, 1))
    return MoveCosts(tuple(planar))


def _hpwl(net: Net) -> float:
    xs = [c for p in net.pins for c in ((p.rect[0], p.rect[2]) if p.rect else (p.at[0],))]
    ys = [c for p in net.pins for c in ((p.rect[1], p.rect[3]) if p.rect else (p.at[1],))]
    return (max(xs) - min(xs)) + (max(ys) - min(ys))


def net_order(design: Design, order: str = "hpwl", *, seed: int | None = None,
              free: list[tuple[int, int]] | None = None) -> list[int]:
    """Indices of design.nets in routing order.

    hpwl: ascending half-perimeter (short nets first), ties by name; -hpwl: descending;
    name: by name; file: as written; pins: fewer pins first, then hpwl, then name;
    constrained: most constrained first, by `free[i]` = (free nodes around net i's most
    crowded pin, around all its pins) ascending, then hpwl, then name (the Router counts
    them on the rasterised grid); random: shuffled by `random.Random(seed)` (seed None = 0).
    """
    nets = design.nets
    idx = list(range(len(nets)))
    if order == "constrained":
        if free is None:
            raise ValueError("order 'constrained' needs the free-node counts of the rasterised grid")
        return sorted(idx, key=lambda i: (free[i], _hpwl(nets[i]), nets[i].name))
    if order == "random":
        random.Random(0 if seed is None else seed).shuffle(idx)
        return idx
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


def _min_octile(points: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Per point ((row, col) pairs), the octile distance to the nearest target; in chunks,
    so that two large pads never build a huge distance matrix."""
    out = np.empty(len(points))
    step = max(1, 1_000_000 // max(len(targets), 1))
    for i0 in range(0, len(points), step):
        out[i0:i0 + step] = _octile(points[i0:i0 + step, None, :], targets[None, :, :]).min(axis=1)
    return out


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


def _forbid_vias(searcher: Searcher, js, rr, cc, saved: list) -> None:
    """Forbid the vias between layers js and js + 1 at nodes (rr, cc), both ways, saving
    the bits into `saved` for `_restore`."""
    js, rr, cc = (np.asarray(a, dtype=np.int64) for a in (js, rr, cc))
    for lay, bit in ((js, _UP_BIT), (js + 1, _DOWN_BIT)):
        ix = (lay, rr, cc)
        saved.append((ix, searcher.forbidden[ix].copy()))
        searcher.forbidden[ix] |= bit


def _among(cells: np.ndarray, of: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """Per row of `cells` (n, 3): whether it is one of the rows of `of`."""
    _, R, C = shape
    return np.isin((cells[:, 0] * R + cells[:, 1]) * C + cells[:, 2], (of[:, 0] * R + of[:, 1]) * C + of[:, 2])


def _trimmed(cells: np.ndarray, tree: np.ndarray, goal: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """A connection's path from the tree to one entry node of the goal pin, cut at the
    first node where it reaches any entry node of that pin and from the last node of the
    tree it leaves: the search aims at one node, and a path that reaches the pin elsewhere
    and runs on through the pin to it is wire inside the pin (merged with it into copper
    wider than either, where it runs along its side)."""
    at = np.flatnonzero(_among(cells, goal, shape))
    if len(at):
        cells = cells[:at[0] + 1]
    on = np.flatnonzero(_among(cells, tree, shape))
    if len(on):
        cells = cells[on[-1]:]
    return cells


def _forbid_entering(searcher: Searcher, nodes: np.ndarray, saved: list) -> None:
    """Forbid every move into the (layer, row, col) `nodes`: the planar moves of their
    neighbours towards them and the vias from the layers above and below, saving the bits
    into `saved` for `_restore`."""
    L, R, C = searcher.blocked.shape
    lay, rr, cc = nodes[:, 0], nodes[:, 1], nodes[:, 2]
    for k in range(8):
        r0, c0 = rr - int(DIRS[k, 0]), cc - int(DIRS[k, 1])
        ok = (r0 >= 0) & (r0 < R) & (c0 >= 0) & (c0 < C)
        ix = (lay[ok], r0[ok], c0[ok])
        saved.append((ix, searcher.forbidden[ix].copy()))
        searcher.forbidden[ix] |= np.uint16(1 << k)
    for dl, bit in ((-1, _UP_BIT), (1, _DOWN_BIT)):
        ok = (lay + dl >= 0) & (lay + dl < L)
        ix = (lay[ok] + dl, rr[ok], cc[ok])
        saved.append((ix, searcher.forbidden[ix].copy()))
        searcher.forbidden[ix] |= bit


def _restore(searcher: Searcher, saved: list) -> None:
    """Put back the searcher's forbidden bits saved into `saved` (`_forbid_vias`,
    `_forbid_entering`, `Router._own_cuts`), last first."""
    while saved:
        ix, old = saved.pop()
        searcher.forbidden[ix] = old


class _Fence:
    """Blocks the ring of nodes just outside rows [r0, r1) x cols [c0, c1) of a (layers,
    rows, cols) array for the duration of a `with`, then puts the ring back as it was."""

    def __init__(self, blocked: np.ndarray, r0: int, r1: int, c0: int, c1: int) -> None:
        _, R, C = blocked.shape
        ca, cb = max(c0 - 1, 0), min(c1 + 1, C)
        self.blocked = blocked
        self.window = (r0, r1, c0, c1)
        self.strips = [(slice(None), r, slice(ca, cb)) for r in (r0 - 1, r1) if 0 <= r < R]
        self.strips += [(slice(None), slice(r0, r1), c) for c in (c0 - 1, c1) if 0 <= c < C]
        self.saved: list[np.ndarray] = []

    def __enter__(self) -> "_Fence":
        self.saved = [self.blocked[s].copy() for s in self.strips]
        for s in self.strips:
            self.blocked[s] = True
        return self

    def __exit__(self, *exc) -> None:
        for s, old in zip(reversed(self.strips), reversed(self.saved)):
            self.blocked[s] = old

    def border(self) -> np.ndarray:
        """The (n, 3) nodes of the window beside its fence, on every layer: a way out of the
        window passes through one of them."""
        L = self.blocked.shape[0]
        r0, r1, c0, c1 = self.window
        _, R, C = self.blocked.shape
        cs, rs = np.arange(c0, c1, dtype=np.int64), np.arange(r0, r1, dtype=np.int64)
        planar = [np.column_stack([np.full(len(cs), r), cs]) for r, side in ((r0, r0 > 0), (r1 - 1, r1 < R)) if side]
        planar += [np.column_stack([rs, np.full(len(rs), c)]) for c, side in ((c0, c0 > 0), (c1 - 1, c1 < C)) if side]
        if not planar:
            return np.zeros((0, 3), dtype=np.int64)
        rc = np.unique(np.concatenate(planar), axis=0)
        lay = np.repeat(np.arange(L, dtype=np.int64), len(rc))
        return np.column_stack([lay, np.tile(rc, (L, 1))])


def _all_layers(boxes: list, layers: int) -> list:
    """A corridor's boxes on every layer: the global route says where a net runs, the
    detailed search chooses the layers (45-degree moves and vias change what fits)."""
    planar = sorted({b[1:] for b in boxes})
    return [(lay, *b) for lay in range(layers) for b in planar]


class _Corridor:
    """Blocks, for the duration of a `with`, every node of the corridor's bounding box that
    lies outside its boxes (layer, r0, c0, r1, c1), and fences the bounding box: a search
    inside then stays in the corridor. `ok` is False (and nothing changes) when one of the
    `needed` nodes lies outside the corridor."""

    def __init__(self, blocked: np.ndarray, boxes: list, needed: np.ndarray) -> None:
        b = np.array(boxes, dtype=np.int64)
        self.blocked = blocked
        self.r0, self.c0 = int(b[:, 1].min()), int(b[:, 2].min())
        self.r1, self.c1 = int(b[:, 3].max()), int(b[:, 4].max())
        L = blocked.shape[0]
        self.mask = np.zeros((L, self.r1 - self.r0, self.c1 - self.c0), dtype=bool)
        for lay, r0, c0, r1, c1 in boxes:
            self.mask[lay, r0 - self.r0:r1 - self.r0, c0 - self.c0:c1 - self.c0] = True
        r, c = needed[:, 1] - self.r0, needed[:, 2] - self.c0
        inside = (r >= 0) & (r < self.mask.shape[1]) & (c >= 0) & (c < self.mask.shape[2])
        self.ok = bool(inside.all()) and bool(self.mask[needed[:, 0], r, c].all())
        self.fence = _Fence(blocked, self.r0, self.r1, self.c0, self.c1)

    def __enter__(self) -> "_Corridor":
        if self.ok:
            view = self.blocked[:, self.r0:self.r1, self.c0:self.c1]
            self.saved = view.copy()
            view |= ~self.mask
            self.fence.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        if self.ok:
            self.fence.__exit__(*exc)
            self.blocked[:, self.r0:self.r1, self.c0:self.c1] = self.saved


class Router:
    """Routes one design; `route()` is the public entry point."""

    def __init__(self, design: Design, *, algorithm: str = "era", order: str = "hpwl",
                 corner_cutting: bool = False, seed: int | None = None, cleanup: bool = True,
                 bounded: bool = True) -> None:
        if algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm must be one of {', '.join(sorted(ALGORITHMS))}, got {algorithm!r}")
        if order not in ORDERS:
            raise ValueError(f"order must be one of {', '.join(ORDERS)}, got {order!r}")
        self.design = design
        self.algorithm = algorithm
        self.order = order
        self.seed = seed
        self.corner_cutting = corner_cutting
        self.cleanup = cleanup
        self.bounded = bounded
        self.window_searches = [0] * (len(WINDOW_MARGINS) + 1)  # searches that ended in each window
        self.walled_in = 0  # searches that failed because the goal is walled in (see _find)
        self.corridors: list[list] | None = None  # per net, its corridor's node boxes (global route)
        self._corridor: list | None = None  # the routing net's, while it routes
        self.corridor_searches = [0, 0]  # connections found in their corridor, and not
        # the net whose own pins `_release` has released on the grid with wires (None: none,
        # or a grid without wires): the free-space labels then hold for its searches
        self._released: int | None = None
        self.timings: dict[str, float] = {}

        t0 = time.perf_counter()
        self.grid = GridGeometry.of(design)
        raster = rasterise(design, self.grid)
        self.hard_blocked = raster.blocked
        self.hard_forb = raster.forbidden
        # the design alone (obstacles, die edge): what rip-up resets a tile to
        self.base_blocked = raster.blocked.copy()
        self.base_forb = raster.forbidden.copy()
        L, R, C = self.grid.shape
        self.shape = (L, R, C)
        self.tech = Tech.of(design)
        self.costs = move_costs(self.tech)
        if self.costs is not None:  # a layer prices its wrong way: exact weighted A*, no clean-up
            self.cleanup = False
        self.stencils = Stencils.of(self.tech, self.grid.pitch)
        self.searcher = Searcher(self.hard_blocked.copy(), corner_cutting=corner_cutting,
                                 via_cost=design.rules.via_cost,
                                 forbidden_moves=self.hard_forb.copy())
        # owners are 0, -1 or a net index + 1: the smallest signed type that holds them (1-2 bytes a node)
        own_t = np.int8 if len(design.nets) < 127 else np.int16 if len(design.nets) < 32767 else np.int32
        self._owner = np.zeros(self.shape, dtype=own_t)
        self._forb_owner = np.zeros(self.shape, dtype=own_t)
        self._pin_forb = np.zeros(self.shape, dtype=np.uint16)
        self._shared_forb: dict[int, dict[int, int]] = {}  # node -> {net: its pin-halo bits}
        self._shared_cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # `_shared_of`
        foreign = StubClearance(design)
        self.sites: list[list[PinSite]] = [[pin_site(design, self.grid, self.hard_blocked, foreign, i, p)
                                            for p in net.pins] for i, net in enumerate(design.nets)]
        self._halo_nodes: list[np.ndarray] = []
        self._halo_forb: list[np.ndarray] = []
        reserved = pin_reservations(design, self.grid, self.sites)  # all nets' at once: the same
        for i, sites in enumerate(self.sites):
            self._reserve(i, sites, reserved[i])
        near = None  # where the last round put access vias: their copper may wall in more pins
        for _ in range(ACCESS_ROUNDS):  # pins whose nodes no wire can leave: a via on the pin
            given = []
            for i, k in self._walled_in_sites(near):
                got = access_via(design, self.grid, self.hard_blocked, foreign, i, design.nets[i].pins[k])
                if got is not None:
                    self.sites[i][k] = got
                    self._reserve(i, [got])  # the via's metal and stub, beside the pin's copper
                    given.append(got.nodes[0, 1:])
            if not given:
                break
            near = np.array(given, dtype=np.int64)
        n = len(design.nets)
        self.results: list[NetResult | None] = [None] * n  # the latest result of each net
        self.paths: list[list[np.ndarray] | None] = [None] * n  # the grid paths of routed nets
        self.reach = halo_reach(self.stencils)  # halo extent from a path node
        self.tile = max(TILE, 2 * self.reach)
        _, R, C = self.shape  # a mask over the tiles, all False between `_uncommit`s
        self.fine = max(FINE_TILE, self.reach)  # `_uncommit`'s tiles, and a mask over them
        self._tiles_marked = np.zeros((-(-R // self.fine), -(-C // self.fine)), dtype=np.bool_)
        self._net_tiles: list[list[tuple[int, int]]] = [[] for _ in range(n)]
        self._tile_nets: dict[tuple[int, int], set[int]] = {}
        self._indexed = False  # whether _net_tiles / _tile_nets are built (`_ensure_index`)
        self.wide = WideCopper(self)  # merged-width spacing: routed nets' wide copper, and the check
        # trees by `_route_tree`'s rule retries: first trees with problems, retries, retries
        # that found no tree (within their limits), nets kept with problems
        self.rule_stats = {"first with problems": 0, "retries": 0, "retries failed": 0, "kept with problems": 0}
        # routed net with rule problems -> (the nodes that make them, how many are short pieces)
        self.problem_at: dict[int, tuple[np.ndarray, int]] = {}
        # (lower layer, row, col) of a routed grid via -> the alternate shape it takes
        # (`era_route.viashape`, after routing); absent: the pair's via
        self.via_alt: dict[tuple[int, int, int], int] = {}
        self.ghost_paths: dict[int, tuple] = {}  # net -> its wire-free route, or why there is none
        self.diagnose_expanded = 0  # nodes expanded by wire-free routes and rip-set checks
        self.ghost_work: dict[int, int] = {}  # net -> nodes its wire-free route expanded
        # failed net -> the pin (its index in the net) its latest route found no way to;
        # `_grow` notes the last such pin in `_unreached`, `route_net` keeps it here
        self.unreached: dict[int, int] = {}
        self._unreached: int | None = None
        # rip-up's limits (era_route.ripup, `limits`): the nodes every search may still expand
        # (None: no limit), and the windows a search may take (None: all, then the whole grid)
        self.work_left: int | None = None
        self.max_windows: int | None = None
        # while set, every search is the weighted A* with this integer price per node entered
        # (`diagnose.crossing_blockers`: routed wires made crossable at a price)
        self.penalty: np.ndarray | None = None
        self.total_expanded = 0  # nodes expanded by every route of every net
        self.components = Components(self)
        free = [self._free_around(i) for i in range(n)] if order == "constrained" else None
        self.order_idx = net_order(design, order, seed=seed, free=free)
        self.timings["rasterise"] = time.perf_counter() - t0

    def _reserve(self, i: int, sites: list[PinSite], reserved: tuple | None = None) -> None:
        """Block, for every net but i, what is too close to net i's pin copper (`reserved`:
        its `pin_reservation`, if already computed)."""
        node_idx, flat, kbits = reserved if reserved is not None else pin_reservation(self.design, self.grid, sites)
        self._shared_cache.clear()  # which nodes several nets' pins share may change
        own = self._owner.reshape(-1)
        cur = own[node_idx]
        own[node_idx] = np.where((cur == 0) | (cur == i + 1), i + 1, -1)
        self.searcher.blocked[np.unravel_index(node_idx, self.shape)] = True
        more = i < len(self._halo_nodes)  # net i's second reservation (an access via): added to its first
        if more:
            self._halo_nodes[i] = np.union1d(self._halo_nodes[i], node_idx)
        else:
            self._halo_nodes.append(node_idx)

        if len(flat):
            uf, inv = np.unique(flat, return_inverse=True)
            mine = np.zeros(len(uf), dtype=np.uint16)  # net i's bits per node
            np.bitwise_or.at(mine, inv, (np.uint16(1) << kbits.astype(np.uint16)).astype(np.uint16))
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
        else:
            uf = np.zeros(0, np.int64)
        if more:
            self._halo_forb[i] = np.union1d(self._halo_forb[i], uf)
        else:
            self._halo_forb.append(uf)

    def use_guides(self, guides: "str | dict") -> dict | None:
        """Give every net a corridor (see `_find`): from this design's own global route
        (`guides="global"`; returns its guides, ISPD 2018 form) or from guides read from a
        file (returns None). A net without guides gets no corridor."""
        from . import groute
        from .guides import guide_boxes, route_guides

        margin = max(groute.track_nodes(self.tech, self.grid.pitch)) if self.tech.layers else 1
        if guides == "global":
            t0 = time.perf_counter()
            # capacities from the grid as every net sees it: obstacles and all the pins' reservations
            gr = groute.route_design(self.design, self.searcher.blocked, self.searcher.forbidden, grid=self.grid,
                                     pins=[[site.nodes for site in sites] for sites in self.sites],
                                     via_cost=self.design.rules.via_cost)
            self.corridors = [_all_layers(gr.corridor(i, margin), len(self.tech.layers))
                              for i in range(len(self.design.nets))]
            self.timings["global_route"] = time.perf_counter() - t0
            return route_guides(gr, self.design)
        if not isinstance(guides, dict):
            raise ValueError(f"guides must be 'global' or a dict of guides, got {guides!r}")
        self.corridors = [_all_layers(guide_boxes(self.design, self.grid, guides.get(net.name, []), margin),
                                      len(self.tech.layers)) or None for net in self.design.nets]
        return None

    def _walled_in_sites(self, near: np.ndarray | None = None) -> list[tuple[int, int]]:
        """(net, pin) of the pin sites that are walled in, once every net's pin reservations
        are on the grid: the free space the net may use around the pin's entry nodes (inside
        the pin, or a stub's node; planar steps without cutting a corner, and vias) is a
        pocket of at most POCKET nodes beyond the pin that holds none of the net's other
        pins, or the pin has no free entry node at all. A bounded search from the pin proves
        it by exhausting the pocket. Such a pin (a narrow one between the
        neighbouring pins of its cell, or one whose stub ends in a pocket) is reached by an
        access via instead, where one fits.
        `near`: (m, 2) rows and columns; only the pins within ACCESS_NEAR halo reaches of one
        of them are looked at (those that new access vias nearby may have walled in)."""
        walled = []
        radius = ACCESS_NEAR * halo_reach(self.stencils)

        def close(nodes: np.ndarray) -> bool:
            d = np.abs(nodes[:, None, 1:] - near[None, :, :]).max(axis=2)
            return bool((d <= radius).any())

        for i, sites in enumerate(self.sites):
            cand = [k for k, st in enumerate(sites)
                    if st.via is None and st.problem is None and len(st.nodes)
                    and (near is None or close(st.nodes))]
            if not cand:
                continue
            self._release(i, True)
            blocked = self.searcher.blocked
            free = [st.nodes[~blocked[tuple(st.nodes.T)]] for st in sites]  # shared nodes may be another's
            for k in cand:
                if not len(free[k]):
                    walled.append((i, k))
                    continue
                goal = next((f[0] for o, f in enumerate(free) if o != k and len(f)), None)
                if goal is None:  # no other pin of the net to search for: no proof either way
                    continue
                got = self.searcher.find(free[k], goal, max_expansions=len(free[k]) + POCKET)
                if got.status == "unreachable":
                    walled.append((i, k))
            self._release(i, False)
        return walled

    def _release(self, i: int, on: bool, hard: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        """Unblock (on=True) or re-block what only net i's own pins block, on a grid whose
        state without pins is `hard` (default: hard_*; base_* for the wire-free routes)."""
        srch = self.searcher
        # one net's pins at a time: the free-space labels know of one net's own nodes
        assert not on or self._released in (None, i), "two nets' pins released at once"
        self._released = i if on and hard is None else None
        hard_blocked, hard_forb = (self.hard_blocked, self.hard_forb) if hard is None else hard
        nodes = self._halo_nodes[i]
        mine = nodes[self._owner.reshape(-1)[nodes] == i + 1]
        ix = np.unravel_index(mine, self.shape)
        srch.blocked[ix] = hard_blocked[ix] if on else True
        forb = self._halo_forb[i]
        owner = self._forb_owner.reshape(-1)[forb]
        mine = forb[owner == i + 1]
        ix = np.unravel_index(mine, self.shape)
        srch.forbidden[ix] = hard_forb[ix] if on else (hard_forb[ix] | self._pin_forb[ix])
        # moves at nodes near several nets' pins: net i may take those that only its own forbid
        shared, others_on = self._shared_of(i)
        if len(shared):
            ix = np.unravel_index(shared, self.shape)
            srch.forbidden[ix] = hard_forb[ix] | (others_on if on else self._pin_forb[ix])

    def _shared_of(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Net i's pin-halo nodes whose moves several nets forbid, and the moves the other
        nets forbid there (built once per net from `_shared_forb`; `_reserve` renews them)."""
        got = self._shared_cache.get(i)
        if got is None:
            forb = self._halo_forb[i]
            nodes = forb[self._forb_owner.reshape(-1)[forb] == -1]
            others = np.zeros(len(nodes), dtype=np.uint16)
            for m, n in enumerate(nodes.tolist()):
                for j, b in self._shared_forb[n].items():
                    if j != i:
                        others[m] |= b
            got = self._shared_cache[i] = (nodes, others)
        return got

    def _commit(self, paths: list[np.ndarray]) -> None:
        """Make a routed net's copper an obstacle for all later nets."""
        for path in paths:  # into the hard state and the searcher's grid alike
            stamp_path(path, self.stencils, self.hard_blocked, self.hard_forb,
                       self.searcher.blocked, self.searcher.forbidden)

    # routed nets: register, remove ---------------------------------------------------------
    def _tiles_of(self, paths: list[np.ndarray], reach: int, T: int | None = None) -> list[tuple[int, int]]:
        """Sorted (tile row, tile col) of every tile (T x T nodes, default the index's) within
        `reach` nodes of the paths."""
        cells = np.concatenate(paths) if paths else np.zeros((0, 3), dtype=np.int64)
        if not len(cells):
            return []
        T = self.tile if T is None else T
        _, R, C = self.shape
        # offsets at most a tile apart, so no tile between the extremes is skipped
        offs = sorted(set(range(-reach, reach + 1, T)) | {reach})
        rr = np.clip(cells[:, 1][:, None] + np.array(offs)[None, :], 0, R - 1) // T
        cc = np.clip(cells[:, 2][:, None] + np.array(offs)[None, :], 0, C - 1) // T
        code = np.unique((rr[:, :, None] * (C // T + 1) + cc[:, None, :]).ravel())
        return [(int(k // (C // T + 1)), int(k % (C // T + 1))) for k in code]

    def _register(self, i: int, paths: list[np.ndarray], wide: list | None = None) -> None:
        """Net i is routed along `paths`, with wide copper `wide` (`WideCopper.parts_of`,
        computed here if not given)."""
        paths = [np.ascontiguousarray(p, dtype=np.int64) for p in paths]  # as stamp_checked_path takes them
        self.paths[i] = paths
        self.wide.commit(i, paths, self.wide.known(i, used_sites(self.sites[i], paths), paths) if wide is None else wide)
        if self._indexed:
            self._index(i)

    def _index(self, i: int) -> None:
        tiles = self._tiles_of(self.paths[i], self.reach)
        self._net_tiles[i] = tiles
        for t in tiles:
            self._tile_nets.setdefault(t, set()).add(i)

    def _ensure_index(self) -> None:
        """Build the tile index of the routed nets at its first use (a design whose nets
        all route never needs it), then keep it up to date in `_register`."""
        if not self._indexed:
            self._indexed = True
            for i, paths in enumerate(self.paths):
                if paths is not None:
                    self._index(i)

    def _nets_in(self, tiles: list[tuple[int, int]]) -> list[int]:
        found: set[int] = set()
        for t in tiles:
            found |= self._tile_nets.get(t, set())
        return sorted(found)

    def _uncommit(self, i: int) -> None:
        """Take routed net i's copper out of the grid, exactly: the fine tiles (`fine` x
        `fine` nodes) within its halo's reach go back to the base state, then the routed
        nets registered in its index tiles are stamped again where their halos reach into
        those fine tiles, and the searcher's fine tiles become hard | pin halos (no net's
        pins are released now). (Stamps are ORs, so any region holding net i's halo would
        do; the fine tiles keep the re-stamping near the net.)"""
        self._ensure_index()
        tiles = self._net_tiles[i]
        for t in tiles:
            self._tile_nets[t].discard(i)
        self._net_tiles[i] = []
        F = self.fine
        fine = self._tiles_of(self.paths[i], self.reach, F)
        for path in self.paths[i]:
            for key in path_vias(path):
                self.via_alt.pop(key, None)
        self.paths[i] = None
        self.wide.remove(i)
        _, R, C = self.shape
        boxes = []  # one box per run of fine tiles along a tile row (`fine` is sorted)
        for tr, tc in fine:
            if boxes and boxes[-1][0] == tr * F and boxes[-1][3] == tc * F:
                boxes[-1] = (tr * F, boxes[-1][1], boxes[-1][2], min(tc * F + F, C))
            else:
                boxes.append((tr * F, min(tr * F + F, R), tc * F, min(tc * F + F, C)))
        was = self.components.before(boxes)
        for r0, r1, c0, c1 in boxes:
            self.hard_blocked[:, r0:r1, c0:c1] = self.base_blocked[:, r0:r1, c0:c1]
            self.hard_forb[:, r0:r1, c0:c1] = self.base_forb[:, r0:r1, c0:c1]
        mask = self._tiles_marked
        at = np.array(fine, dtype=np.int64).reshape(-1, 2)
        mask[at[:, 0], at[:, 1]] = True
        for j in self._nets_in(tiles):  # the parts of their paths whose halos reach into the fine tiles
            for path in self.paths[j]:
                stamp_checked_path(path, self.stencils, self.hard_blocked, self.hard_forb, tiles=mask, tile=F)
        mask[at[:, 0], at[:, 1]] = False
        for r0, r1, c0, c1 in boxes:
            w = (slice(None), slice(r0, r1), slice(c0, c1))
            self.searcher.blocked[w] = self.hard_blocked[w] | (self._owner[w] != 0)
            self.searcher.forbidden[w] = self.hard_forb[w] | self._pin_forb[w]
        self.components.freed(boxes, was)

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
            self.results[i] = res
            return res

        self._release(i, True)
        self._unreached = None
        self.unreached.pop(i, None)
        self._corridor = self.corridors[i] if self.corridors is not None else None
        try:
            paths, expanded, reason, wide, problems, where, shorts = self._route_tree(i, sites)
        finally:
            self._corridor = None
            self._release(i, False)
        res.expanded = expanded
        self.total_expanded += expanded
        self.problem_at.pop(i, None)
        if reason is None:
            self._commit(paths)
            self._register(i, paths, wide)
            fill_geometry(res, self.design, self.grid, used_sites(sites, paths), paths)
            res.status = "routed"
            res.problems = problems
            if problems:
                self.problem_at[i] = (where, shorts)
        else:
            res.reason = reason
            if self._unreached is not None:
                self.unreached[i] = self._unreached
        res.time_s = time.perf_counter() - t0
        self.results[i] = res
        return res

    def _free(self, nodes: np.ndarray, searcher: Searcher | None = None) -> np.ndarray:
        blocked = (self.searcher if searcher is None else searcher).blocked
        return nodes[~blocked[nodes[:, 0], nodes[:, 1], nodes[:, 2]]]

    def _escaping(self, nodes: np.ndarray, searcher: Searcher, margin: int = 4) -> np.ndarray:
        """The entry nodes of a pin from which a wire can leave the window of the pin's nodes
        grown by `margin`: a node walled in by obstacles and other nets' pins (a corner of a
        pin of several shapes) would make the search to it fail. All of them if none escape."""
        if len(nodes) < 2:
            return nodes
        L, R, C = self.shape
        r0, r1 = max(int(nodes[:, 1].min()) - margin, 0), min(int(nodes[:, 1].max()) + margin + 1, R)
        c0, c1 = max(int(nodes[:, 2].min()) - margin, 0), min(int(nodes[:, 2].max()) + margin + 1, C)
        free = np.ascontiguousarray(~searcher.blocked[:, r0:r1, c0:c1])
        reach = escaping(free, np.ascontiguousarray(searcher.forbidden[:, r0:r1, c0:c1]))
        ok = reach[nodes[:, 0], nodes[:, 1] - r0, nodes[:, 2] - c0]
        return nodes[ok] if ok.any() else nodes

    def _route_tree(self, i: int, sites: list[PinSite]):
        """(paths, expanded, reason or None, wide copper, problems, where, shorts): net i's
        tree and the stubs that bring its pieces up to their layer's minimum area, its wide
        copper (`WideCopper.check`), how many rule problems the kept tree has, the (layer,
        row, col) nodes that make them (of each short piece and each merged-width spacing
        problem; `era_route.repair` rips up the nets around them), and how many of them are
        short pieces (the rest are merged-width spacing). Where the tree falls
        short of a rule it cannot keep by construction, it is grown again, at most
        RULE_RETRIES times, without what broke the rule (each retry within its windows and
        RETRY_EFFORT times the work so far), and the tree with the fewest problems is kept
        (the first of equals), so a net routes no worse than its first tree:
        - a piece no stub can grow (a via stack walled in by other nets' wires) is made by
          vias: the next tree may not take them (`minarea.short_vias`);
        - copper merged with the net's pins into a width whose spacing-table row the copper
          next to it does not keep, or copper too close to another routed net's such copper
          (`WideCopper.check`): the next tree may not enter the path nodes that make it."""
        net = self.design.nets[i]
        no_vias = np.zeros((0, 3), dtype=np.int64)
        no_nodes = np.zeros((0, 3), dtype=np.int64)
        best, expanded = None, 0
        for attempt in range(RULE_RETRIES + 1):
            if attempt == 0:
                paths, exp, reason = self._grow_tree(net, sites)
            else:  # a retry searches its windows only, with a bounded effort: it may fail, cheaply
                cap = RETRY_EFFORT * max(expanded, RETRY_FLOOR)
                with ripup_mod.limits(self, cap, len(WINDOW_MARGINS)):
                    paths, exp, reason = self._grow_tree(net, sites, no_vias=no_vias, no_nodes=no_nodes)
            expanded += exp
            self.rule_stats["retries"] += attempt > 0
            if reason is not None:
                self.rule_stats["retries failed"] += attempt > 0
                break
            used = used_sites(sites, paths)
            stubs, short = min_area_stubs(self, used, paths)
            wide, makers, parts = self.wide.check(i, used, paths + stubs)
            if best is None or len(short) + wide < best[1]:
                where = np.unique(np.concatenate([c for _, c in short] + [makers]), axis=0) \
                    if short or wide else np.zeros((0, 3), dtype=np.int64)
                best = (paths + stubs, len(short) + wide, parts, where, len(short))
            self.rule_stats["first with problems"] += attempt == 0 and bool(short or wide)
            if not short and not wide:
                break
            more_vias = np.unique(np.concatenate([no_vias, short_vias(paths, short)]), axis=0)
            more_nodes = np.unique(np.concatenate([no_nodes, makers]), axis=0)
            if len(more_vias) == len(no_vias) and len(more_nodes) == len(no_nodes):
                break
            no_vias, no_nodes = more_vias, more_nodes
        if best is None:
            return paths, expanded, reason, [], 0, np.zeros((0, 3), dtype=np.int64), 0
        self.rule_stats["kept with problems"] += best[1] > 0
        return best[0], expanded, None, best[2], best[1], best[3], best[4]

    def recount(self, i: int) -> int:
        """Net i's rule problems counted again on the grid as it is now, and kept if fewer
        (updating its result): its short pieces as its route found them, its merged-width
        spacing against the routed nets around it now, so that a problem with a net that
        has since moved away is gone. Never more: a net counts its problems with the nets
        routed before it, and one routed after it counts theirs."""
        got = self.problem_at.get(i)
        if got is None or self.paths[i] is None:
            return 0
        shorts = got[1]
        paths = self.paths[i]
        now = min(shorts + self.wide.check(i, used_sites(self.sites[i], paths), paths)[0], self.results[i].problems)
        self.results[i].problems = now
        if not now:
            del self.problem_at[i]
        return now

    def _grow_tree(self, net: Net, sites: list[PinSite], searcher: Searcher | None = None,
                   entries: list[np.ndarray] | None = None, no_vias: np.ndarray | None = None,
                   no_nodes: np.ndarray | None = None):
        """(paths, expanded, reason or None) of net's tree on `searcher` (default: the
        router's grid, with wires; a searcher passed explicitly is a grid without other nets'
        wires, see `wire_free_routes`, and the reasons say so).
        `entries`: the pins' entry nodes (default: their free nodes); when a search fails,
        the tree is grown once more from the entry nodes a wire can leave (`_escaping`).
        `no_vias`: (lower layer, row, col) of vias the tree may not take; `no_nodes`: (layer,
        row, col) of nodes it may not enter (nor start from: a pin that would keep no entry
        node keeps its own). They stay free: a 45-degree move past one is no corner cut."""
        wires = searcher is None
        searcher = self.searcher if searcher is None else searcher
        retry = entries is None
        if entries is None:
            entries = [self._free(site.nodes, searcher) for site in sites]
            if no_nodes is not None and len(no_nodes):  # a pin that would keep no entry keeps its own
                kept = [e[~_among(e, no_nodes, self.shape)] for e in entries]
                for k, e in zip(kept, entries):
                    if not len(k) and len(e):  # ... and the way into them
                        no_nodes = no_nodes[~_among(no_nodes, e, self.shape)]
                entries = [k if len(k) else e for k, e in zip(kept, entries)]
        for site, free in zip(sites, entries):
            if len(free) == 0:
                return [], 0, (f"pin {site.pin.path} is too close to another net's pin"
                               f"{' or wire' if wires else ''}: none of its grid nodes can take a wire")
        saved: list = []  # the searcher's via bits this net's own cut spacing changed
        try:
            self._own_cuts(searcher, sites, None, saved)
            if no_vias is not None and len(no_vias):
                _forbid_vias(searcher, no_vias[:, 0], no_vias[:, 1], no_vias[:, 2], saved)
            if no_nodes is not None and len(no_nodes):
                _forbid_entering(searcher, no_nodes, saved)
            return self._grow(net, sites, searcher, entries, wires, retry, saved, no_vias, no_nodes)
        finally:
            _restore(searcher, saved)

    def _grow(self, net, sites, searcher, entries, wires, retry, saved, no_vias, no_nodes):
        tree = entries[0]
        paths: list[np.ndarray] = []
        expanded = 0
        # per pin not yet joined, per entry node: its octile distance (layer ignored) to the
        # nearest node of the tree, kept up to date as the tree grows
        near = {j: _min_octile(entries[j][:, 1:], tree[:, 1:]) for j in range(1, len(sites))}
        for _ in range(len(sites) - 1):
            # the next pin: nearest to any node of the tree (the first of equals)
            j = min(near, key=lambda o: (float(near[o].min()), o))
            a = int(np.argmin(near.pop(j)))
            goal = entries[j][a]
            path, exp = self._find(searcher, tree, goal)
            expanded += exp
            cut_failed = False  # found only ways whose own vias break their cut spacing
            for _attempt in range(MAX_CUT_RETRIES):
                bad = self._cut_conflict(path.cells) if path.found else None
                if bad is None:
                    break
                # two vias of this one path too close for their cut spacing: forbid the later
                # one's site for the rest of the net and search again; if that leaves no way,
                # forbid the earlier one's instead
                jj, later, earlier = bad
                for site in (later, earlier):
                    mark = len(saved)
                    _forbid_vias(searcher, [jj], [site[0]], [site[1]], saved)
                    path, exp = self._find(searcher, tree, goal)
                    expanded += exp
                    if path.found:
                        break
                    while len(saved) > mark:  # no way without that via: undo, try the other
                        ix, old = saved.pop()
                        searcher.forbidden[ix] = old
                if not path.found:
                    cut_failed = True
                    break
            else:
                if path.found and self._cut_conflict(path.cells) is not None:
                    path = dataclasses.replace(path, found=False)
                    cut_failed = True
            if not path.found and retry:
                kept = [self._escaping(e, searcher) for e in entries]
                if any(len(k) != len(e) for k, e in zip(kept, entries)):
                    _restore(searcher, saved)
                    again = self._grow_tree(net, sites, None if wires else searcher, kept, no_vias, no_nodes)
                    return again[0], expanded + again[1], again[2]
            if not path.found:
                self._unreached = j
            if not path.found and cut_failed:
                return paths, expanded, (f"no path from the routed part of the net to pin "
                                         f"{sites[j].pin.path} whose own vias keep their via layer's "
                                         f"cut spacing")
            if not path.found:
                return paths, expanded, (f"no path from the routed part of the net to pin "
                                         f"{sites[j].pin.path} (every way is blocked by obstacles"
                                         f"{WITH_WIRES if wires else WITHOUT_WIRES})")
            cells = _trimmed(path.cells, tree, entries[j], self.shape)
            paths.append(cells)
            self._own_cuts(searcher, None, cells, saved)
            grown = np.concatenate([cells, entries[j]])
            tree = np.concatenate([tree, grown])
            for o in near:
                np.minimum(near[o], _min_octile(entries[o][:, 1:], grown[:, 1:]), out=near[o])
        return paths, expanded, None

    def _cut_conflict(self, cells: np.ndarray):
        """(pair, (row, col) of the later, (row, col) of the earlier) of two vias along one
        path whose cuts come closer than their via layer's cut spacing, or None."""
        if len(cells) < 2:
            return None
        ks = np.nonzero(cells[1:, 0] != cells[:-1, 0])[0]
        if len(ks) < 2:
            return None
        seen: list[tuple[int, int, int]] = []
        for k in ks.tolist():
            j = int(min(cells[k, 0], cells[k + 1, 0]))
            r, c = int(cells[k, 1]), int(cells[k, 2])
            off = self.stencils.cuts[j]
            for j2, r2, c2 in seen:
                if j2 == j and (r2, c2) != (r, c) and len(off) and \
                        ((off[:, 0] == r2 - r) & (off[:, 1] == c2 - c)).any():
                    return j, (r, c), (r2, c2)
            seen.append((j, r, c))
        return None

    def _own_cuts(self, searcher: Searcher, sites: list[PinSite] | None, cells: np.ndarray | None,
                  saved: list) -> None:
        """Cut spacing within one net: forbid, for the rest of its tree, the vias of a pair
        whose cut would come closer than the cut spacing to a via of the net so far (the
        access vias of its `sites`, or the vias along a path's `cells`). Saves the bits it
        changes into `saved` (`_restore` puts them back)."""
        tech, st = self.tech, self.stencils
        _, R, C = self.shape
        found = []  # (pair, rows, cols) of the via sites to forbid
        for site in sites or ():
            near_cut = access_cut_sites(tech, self.grid, site)
            if near_cut is not None:
                found.append(near_cut)
        if cells is not None and len(cells) > 1:
            for k in np.nonzero(cells[1:, 0] != cells[:-1, 0])[0].tolist():
                j = int(min(cells[k, 0], cells[k + 1, 0]))
                off = st.cuts[j]
                off = off[(off[:, 0] != 0) | (off[:, 1] != 0)]  # the via itself stays allowed
                if len(off):
                    rr, cc = cells[k, 1] + off[:, 0], cells[k, 2] + off[:, 1]
                    ok = (rr >= 0) & (rr < R) & (cc >= 0) & (cc < C)
                    found.append((j, rr[ok], cc[ok]))
        for j, rr, cc in found:
            _forbid_vias(searcher, np.full(len(rr), j), rr, cc, saved)

    def _find(self, searcher: Searcher, tree: np.ndarray, goal: np.ndarray):
        """(path, nodes expanded) from the tree to the goal, searched first in a window
        around both (the bounding box grown by WINDOW_MARGINS), widened while the goal is
        not found in it, and at last on the whole grid. A window is fenced by blocking the
        ring of nodes just outside it (restored after), so the search inside costs work
        proportional to the window, not to the grid. When the first window fails, a goal
        that the free-space labels put apart from the tree (`era_route.components`) has no
        way, at no search cost, and one that is walled in is recognised at the cost of its
        pocket (`_from_goal`). What searches that prove there is no way expand pays for the
        labels."""
        proved = self.components.proved
        path, expanded = self._seek(searcher, tree, goal)
        # what labels made now would have saved: a search free of rip-up's limits that proved
        # there is no way (not one the labels proved, nor one cut short)
        if path.status == "unreachable" and self.components.proved == proved and self.work_left is None \
                and self.max_windows is None and self._labelled(searcher):
            self.components.failed(expanded)
        return path, expanded

    def _labelled(self, searcher: Searcher) -> bool:
        """Whether the search is on the grid the free-space labels describe: the router's,
        with wires, the routing net's own pins released."""
        return self._released is not None and searcher is self.searcher and self.penalty is None

    def _apart(self, searcher: Searcher, tree: np.ndarray, goal: np.ndarray) -> bool:
        """Whether the free-space labels prove that no search of the net being routed
        joins the tree to the goal."""
        return self._labelled(searcher) and self.components.apart(self._released, tree, goal)

    def _seek(self, searcher: Searcher, tree: np.ndarray, goal: np.ndarray):
        L, R, C = self.shape
        expanded = 0
        if self._corridor and searcher is self.searcher:  # the net's global-route corridor first
            with _Corridor(searcher.blocked, self._corridor, np.vstack([tree, goal[None]])) as fence:
                if fence.ok:
                    path = self._search(searcher, tree, goal)
                    expanded += path.expanded
                    if path.found:
                        self.corridor_searches[0] += 1
                        return path, expanded
            self.corridor_searches[1] += 1
        if self.bounded:
            lo = np.minimum(tree[:, 1:].min(axis=0), goal[1:])
            hi = np.maximum(tree[:, 1:].max(axis=0), goal[1:]) + 1
            span = int((hi - lo).max())
            reachable = False  # a search from the goal has met the tree
            whole = False  # a window reached the whole grid
            searched = False  # a window was searched
            for w, (least, times) in enumerate(WINDOW_MARGINS[:self.max_windows]):
                m = max(least, int(math.ceil(times * span)))
                r0, c0 = (int(v) for v in np.maximum(lo - m, 0))
                r1, c1 = int(min(hi[0] + m, R)), int(min(hi[1] + m, C))
                if r0 == 0 and c0 == 0 and r1 == R and c1 == C:
                    whole = True
                    break
                with _Fence(searcher.blocked, r0, r1, c0, c1) as fence:
                    path = self._search(searcher, tree, goal)
                    # exhausted without reaching the window's edge: the tree is walled in
                    shut = path.status == "unreachable" and not searcher.discovered(fence.border()).any()
                expanded += path.expanded
                searched = True
                if path.found:
                    self.window_searches[w] += 1
                    return path, expanded
                if shut:
                    self.walled_in += 1
                    return path, expanded
                if w == 0 and self._apart(searcher, tree, goal):
                    return dataclasses.replace(path, status="unreachable"), expanded
                if self.work_left is not None and self.work_left <= 1:
                    return path, expanded  # rip-up's work limit: no wider search
                if not reachable:  # the goal may be walled in: then nothing wider can help
                    back = self._from_goal(searcher, tree, goal, L * (r1 - r0) * (c1 - c0), False)
                    expanded += back.expanded
                    if back.status == "unreachable":
                        return back, expanded
                    reachable = back.found
            if self.max_windows is not None and not whole:
                return path, expanded
            if not searched and self._apart(searcher, tree, goal):  # the first window is the grid
                return self._none("unreachable"), expanded
            if not reachable and expanded:  # before the whole grid: the goal's side, up to half of it
                back = self._from_goal(searcher, tree, goal, L * R * C // 2, self.cleanup)
                expanded += back.expanded
                if back.status == "unreachable":
                    return back, expanded
                if back.found:  # the same way, walked from the tree
                    self.window_searches[-1] += 1
                    return dataclasses.replace(back, cells=back.cells[::-1].copy()), expanded
        path = self._search(searcher, tree, goal)
        self.window_searches[-1] += 1
        return path, expanded + path.expanded

    def _search(self, searcher: Searcher, start, goal, cap: int = 0, cleanup: bool | None = None):
        """One query with the router's algorithm and clean-up, or, where a layer prices its
        wrong way or `penalty` is set, the exact weighted A* with those costs; of at most `work_left` expansions
        when that is set (a query that reaches it ends "limit" and uses it up)."""
        left = self.work_left
        if left is not None:
            if left <= 1:  # used up: no query (a kernel cap of 0 would mean no limit)
                return self._none("limit")
            cap = left - 1 if cap == 0 else min(cap, left - 1)  # the kernel stops after cap + 1
        if self.costs is not None or self.penalty is not None:
            path = searcher.find(start, goal, algorithm="weighted", max_expansions=cap, costs=self.costs,
                                 penalty=self.penalty)
        else:
            path = searcher.find(start, goal, algorithm=self.algorithm, max_expansions=cap,
                                 cleanup=self.cleanup if cleanup is None else cleanup)
        if left is not None:
            self.work_left = left - path.expanded
        return path

    def _none(self, status: str) -> Path:
        """The result of a query not made: no path, nothing expanded, `status`."""
        weighted = self.costs is not None or self.penalty is not None
        return Path(False, np.empty((0, 3), dtype=np.int64), 0.0, 0, 0.0, 0,
                    "weighted" if weighted else self.algorithm, status)

    def _from_goal(self, searcher: Searcher, tree: np.ndarray, goal: np.ndarray, cap: int, cleanup: bool):
        """A search from the goal to the tree's node nearest to it, of at most `cap`
        expansions: `found`, `limit`, or `unreachable` when it exhausted the goal's part of
        the grid without reaching any tree node, which proves there is no way (every
        forbidden move is forbidden at both ends, so reachability is symmetric). A goal that
        is walled in so costs its pocket, where the windows and the whole grid would be
        searched in vain."""
        near = tree[int(np.argmin(np.abs(tree[:, 1:] - goal[1:]).max(axis=1)))]
        back = self._search(searcher, goal, near, cap, cleanup)
        if back.status == "unreachable":
            if searcher.discovered(tree).any():  # it met another tree node: no proof
                return dataclasses.replace(back, status="limit")
            self.walled_in += 1
        return back

    # diagnosis and rip-up: era_route.diagnose, era_route.ripup -------------------------------
    def wire_free_routes(self, nets: list[int]) -> None:
        diagnose.wire_free_routes(self, nets)

    def blockers(self, paths: list[np.ndarray], exclude: int = -1) -> list[int]:
        return diagnose.blockers(self, paths, exclude)

    def explain(self, i: int) -> list[int] | None:
        return diagnose.explain(self, i)

    def ripup(self, passes: int, deadline: float | None = None, budget: int | None = None,
              phase: Callable[[str, int, int], None] | None = None,
              net_effort: float | None = RIPUP_NET_EFFORT) -> RipupSummary:
        return ripup_mod.ripup(self, passes, deadline, budget, phase, net_effort)

    def _free_around(self, i: int) -> tuple[int, int]:
        """(free nodes around net i's most crowded pin, around all its pins): nodes within
        CONSTRAINED_RADIUS of a pin's entry nodes, on any layer, that net i may use
        (not blocked by obstacles or by other nets' pin reservations)."""
        _, R, C = self.shape
        rad = CONSTRAINED_RADIUS
        counts = []
        for site in self.sites[i]:
            if not len(site.nodes):
                counts.append(0)
                continue
            r0, c0 = np.maximum(site.nodes[:, 1:].min(axis=0) - rad, 0)
            r1, c1 = site.nodes[:, 1:].max(axis=0) + rad + 1
            w = (slice(None), slice(r0, r1), slice(c0, c1))
            own = self._owner[w]
            counts.append(int(np.count_nonzero(~self.base_blocked[w] & ((own == 0) | (own == i + 1)))))
        return (min(counts), sum(counts)) if counts else (0, 0)

def route(design: Design, *, algorithm: str = "era", order: str = "hpwl", corner_cutting: bool = False,
          progress: Callable[[int, int, NetResult], None] | None = None,
          max_nodes: int | None = None, seed: int | None = None, ripup: bool = True,
          ripup_passes: int = 3, ripup_time_s: float | None = None, ripup_effort: float | None = RIPUP_EFFORT,
          ripup_net_effort: float | None = RIPUP_NET_EFFORT, cleanup: bool = True, bounded: bool = True,
          phase: Callable[[str, int, int], None] | None = None,
          guides: "str | dict | None" = None) -> RoutingResult:
    """Route every net of `design`; failed nets are reported (with the reason: no path at
    all, or the routed nets in the way), not raised.

    order: one of ORDERS; seed: the seed of order "random" (None = 0). ripup: rip up and
    reroute the nets in a failed net's way, for at most `ripup_passes` passes and
    `ripup_time_s` seconds (None = no limit; a limit that is reached makes the result depend
    on the machine's speed), and at most `ripup_effort` times the nodes the first pass
    expanded (None = no limit; deterministic: the default makes every run stop by itself in
    time proportional to the first pass); each failed net's trials expand at most
    `ripup_net_effort` times the work of the nets involved and search in windows only
    (`era_route.ripup`; None = no per-net limit, and searches may take the whole grid).
    With `ripup`, rule repair follows (`era_route.repair`: the nets the router left with
    rule problems, rerouted with their neighbours ripped up), within REPAIR_EFFORT times
    the first pass's nodes whatever the rip-up limits (no time limit: it is deterministic).
    cleanup: shorten each found path with `era_route.cleanup` before it is committed (same
    end nodes, legal on the same grid, never costlier). bounded: search each connection in
    a window around it first, widening only when the goal is not found there
    (`Router._find`); False searches the whole grid every time.
    progress(done, total, net_result) is called after each net of the first pass (the CLI's
    progress bar); phase(label, done, total) for the phases after it (each rip-up pass over
    its failed nets, each rule-repair pass, the final diagnosis).
    A grid of more than `max_nodes` nodes (default: what fits in the available memory) is
    refused with `ResourceLimitError` before anything is allocated.
    guides: None (no global route), "global" (route every net on GCells first,
    `era_route.groute`, and search each net in its corridor first; the result's `guides`
    then holds them in the ISPD 2018 form), or guides as `era_route.guides.read_guides`
    returns them (another tool's global route), used the same way. A connection not found
    in its corridor is searched as without guides.
    """
    if isinstance(ripup_passes, bool) or not isinstance(ripup_passes, (int, np.integer)) or ripup_passes < 0:
        raise ValueError(f"ripup_passes must be an int >= 0, got {ripup_passes!r}")
    if ripup_time_s is not None and (isinstance(ripup_time_s, bool)
                                     or not isinstance(ripup_time_s, (int, float, np.integer, np.floating))
                                     or not math.isfinite(ripup_time_s) or ripup_time_s < 0):
        raise ValueError(f"ripup_time_s must be a number >= 0 or None, got {ripup_time_s!r}")
    if ripup_effort is not None and (isinstance(ripup_effort, bool)
                                     or not isinstance(ripup_effort, (int, float, np.integer, np.floating))
                                     or not math.isfinite(ripup_effort) or ripup_effort < 0):
        raise ValueError(f"ripup_effort must be a number >= 0 or None, got {ripup_effort!r}")
    if ripup_net_effort is not None and (isinstance(ripup_net_effort, bool)
                                         or not isinstance(ripup_net_effort, (int, float, np.integer, np.floating))
                                         or not math.isfinite(ripup_net_effort) or ripup_net_effort < 0):
        raise ValueError(f"ripup_net_effort must be a number >= 0 or None, got {ripup_net_effort!r}")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))):
        raise ValueError(f"seed must be an int or None, got {seed!r}")
    check_vias(design.layers, design.vias)  # a design made in Python, not by the loaders
    check_grid_size(design, max_nodes)
    warmup()  # load the compiled kernels now, so the first net's time is its own
    halo_warmup()
    if phase is not None:
        phase("rasterising", 0, 0)
    router = Router(design, algorithm=algorithm, order=order, corner_cutting=corner_cutting, seed=seed,
                    cleanup=cleanup, bounded=bounded)
    written_guides = None
    if guides is not None:
        if phase is not None:
            phase("global route" if guides == "global" else "reading guides", 0, 0)
        written_guides = router.use_guides(guides)
    t0 = time.perf_counter()
    total = len(router.order_idx)
    for n, i in enumerate(router.order_idx):
        r = router.route_net(i)
        if progress is not None:
            progress(n + 1, total, r)
    phases = {"first pass": time.perf_counter() - t0}
    first_pass = [router.results[i].expanded for i in router.order_idx]
    # the first pass's work, at least a floor, so that a first pass that expanded almost
    # nothing still leaves rip-up and repair room for a few searches
    first_work = max(router.total_expanded, RIPUP_FLOOR * len(router.order_idx))
    stats, repaired = RipupSummary(), RepairSummary()
    if ripup:
        deadline = None if ripup_time_s is None else time.perf_counter() + ripup_time_s
        budget = None if ripup_effort is None else int(ripup_effort * first_work)
        t1 = time.perf_counter()
        stats = router.ripup(ripup_passes, deadline, budget, phase, ripup_net_effort)
        t2 = time.perf_counter()
        repaired = repair_mod.repair(router, int(REPAIR_EFFORT * first_work), phase)
        phases["rip-up"], phases["repair"] = t2 - t1, time.perf_counter() - t2
    t4 = time.perf_counter()
    if router.problem_at:
        if phase is not None:
            phase("via shapes", 0, 0)
        repaired.vias_reshaped, repaired.problems_routed, repaired.problems_final = reshape_vias(router)
    phases["via shapes"] = time.perf_counter() - t4
    t3 = time.perf_counter()
    failed = [i for i in router.order_idx if router.results[i].status != "routed"]
    label = f"diagnosis: {len(failed)} failed net{'s' if len(failed) != 1 else ''}"
    if phase is not None and failed:
        phase(label, 0, len(failed))
    router.wire_free_routes(failed)
    for k, i in enumerate(failed):  # the final reason of every net still failing
        router.explain(i)
        if phase is not None:
            phase(label, k + 1, len(failed))
    stats.expanded = router.total_expanded + router.diagnose_expanded - sum(r.expanded for r in router.results)
    phases["diagnosis"] = time.perf_counter() - t3
    router.timings["route"] = time.perf_counter() - t0
    return RoutingResult(design=design, nets=[router.results[i] for i in router.order_idx],
                         algorithm=algorithm, order=order, timings=dict(router.timings),
                         seed=(0 if seed is None else int(seed)) if order == "random" else None,
                         cleanup=router.cleanup, ripup=stats, repair=repaired, guides=written_guides,
                         corridor_searches=tuple(router.corridor_searches) if guides is not None else None,
                         first_pass_expanded=first_pass, route_phases=phases,
                         proved_apart=(router.components.proved, router.components.labellings))
