"""Shortest paths on an 8-connected grid: `find_path` and the reusable `Searcher`.

The algorithms (see docs/algorithm.md):

- ``"era"``: ERA* (Ammar): the detour penalty D, assigned once when a node is discovered
  from the 28 lookup matrices, never updated; stops when the goal is discovered.
- ``"ra"``: relaxed A*: g frozen at discovery, queue ordered by f = g + h; stops when the
  goal is discovered. With exact arithmetic and the same FIFO tie-break it orders the
  queue exactly as ERA* does, so it returns the same path: it is the baseline that shows
  what the lookup tables save.
- ``"astar"``: exact A* (g updated when a shorter way is found, stops when the goal is
  expanded): optimal paths, the reference.

Costs: 1 per orthogonal move, sqrt(2) per diagonal, `via_cost` per layer change; the
heuristic is the octile distance, which ignores the layer.

Weighted costs (`WEIGHTED_ALGORITHMS`, with `costs=MoveCosts(...)` and/or `penalty=`):

- ``"weighted"``: exact A* with integer multipliers per layer and move class (horizontal,
  vertical, diagonal; 0 bans the class), integer per-pair via costs (or `via_cost`), and an
  optional non-negative integer penalty per node, paid on entering it. Heuristic: the
  octile distance to the goals' bounding box times the smallest multiplier (admissible and
  consistent), so the path is optimal; the goal may be a set of cells.
- ``"weighted-dijkstra"``: the same search with no heuristic.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from . import cleanup as CL
from . import kernels as K
from .errors import SearchError

ALGORITHMS = {"era": K.ALG_ERA, "ra": K.ALG_RA, "astar": K.ALG_ASTAR}
WEIGHTED_ALGORITHMS = ("weighted", "weighted-dijkstra")  # the searches that take costs= and penalty=
MAX_MULTIPLIER = 1000  # a planar multiplier or integer via cost (keys stay far below KEY_LIMIT)
PENALTY_DTYPES = (np.dtype(np.uint8), np.dtype(np.uint16), np.dtype(np.int32))
MAX_VIA_COST = 1000.0  # the bucket queue spans the largest step cost
POOL_START = 1 << 22  # int32 of an ERA*/RA* entry pool at first (16 MB, touched only as used)
SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True)
class Path:
    """A search result. `cells` runs from a start to the goal: (n, 2) rows/cols for a 2-D
    grid, (n, 3) layer/row/col for a 3-D one; empty when not found."""

    found: bool
    cells: np.ndarray
    length: float  # planar length in grid steps, recomputed from cells
    vias: int  # layer changes along the path
    cost: float  # length + vias * via_cost
    expanded: int  # nodes taken off the open list (by every run of a query whose entry pool was grown)
    algorithm: str
    status: str  # "found", "unreachable" or "limit"

    def __len__(self) -> int:
        return len(self.cells)


def _new_path(found, cells, length, vias, cost, expanded, algorithm, status) -> Path:
    """Path(...) without the frozen dataclass's __init__ (eight object.__setattr__ calls,
    ~1 us of a ~4 us trivial query): the same instance, its fields set in its __dict__."""
    p = _new(Path)
    d = p.__dict__  # stores into it: half the time of a dict literal set as __dict__ or of update()
    d["found"] = found
    d["cells"] = cells
    d["length"] = length
    d["vias"] = vias
    d["cost"] = cost
    d["expanded"] = expanded
    d["algorithm"] = algorithm
    d["status"] = status
    return p


_new = object.__new__
_empty = np.empty
_I64 = np.int64


def _entry_point(disp, args: tuple):
    """The compiled entry of the numba dispatcher `disp` for the types of `args`: calling it skips
    numba's type dispatch (~0.5 us of a 20-argument call), so it must be given arguments of
    exactly these types; `disp` itself where there is none (NUMBA_DISABLE_JIT)."""
    overloads = getattr(disp, "overloads", None)
    if overloads is None:
        return disp
    sig = tuple(disp.typeof_pyval(a) for a in args)
    if sig not in overloads:
        disp.compile(sig)  # loads it from numba's cache if it is there
    # (numba's CompileResult has had `entry_point` for years; a numba without it gets the
    # dispatcher, slower by its type dispatch, not wrong)
    return getattr(overloads[sig], "entry_point", disp)


def _int_field(v, name: str, lo: int, hi: int) -> int:
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
        raise SearchError(f"{name} must be an integer in {lo}..{hi}, got {v!r}")
    return int(v)


@dataclass(frozen=True)
class MoveCosts:
    """Integer move prices for `algorithm="weighted"` / `"weighted-dijkstra"`.

    `planar`: one (horizontal, vertical, diagonal) triple of multipliers for every layer, or
    one triple per layer: a horizontal move (same row) costs h, a vertical one v, a diagonal
    d * sqrt(2); 0 bans that move class on the layer. `via`: None (every via costs the
    searcher's `via_cost`), one integer for every layer pair, or one per pair (l, l + 1).
    Values are integers in 0..MAX_MULTIPLIER; lists are stored as tuples."""

    planar: tuple = (1, 1, 1)
    via: int | tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        pl = self.planar
        if not isinstance(pl, (tuple, list)) or len(pl) == 0:
            raise SearchError(f"costs.planar must be an (h, v, d) triple or a sequence of them, got {pl!r}")
        triples = [pl] if not isinstance(pl[0], (tuple, list)) else list(pl)
        out = []
        for i, t in enumerate(triples):
            name = "costs.planar" if triples[0] is pl else f"costs.planar[{i}]"
            if not isinstance(t, (tuple, list)) or len(t) != 3:
                raise SearchError(f"{name} must be an (h, v, d) triple of integers, got {t!r}")
            out.append(tuple(_int_field(x, f"{name}[{j}]", 0, MAX_MULTIPLIER) for j, x in enumerate(t)))
        object.__setattr__(self, "planar", out[0] if triples[0] is pl else tuple(out))
        via = self.via
        if via is not None:
            if isinstance(via, (tuple, list)):
                via = tuple(_int_field(x, f"costs.via[{j}]", 0, MAX_MULTIPLIER) for j, x in enumerate(via))
            else:
                via = _int_field(via, "costs.via", 0, MAX_MULTIPLIER)
            object.__setattr__(self, "via", via)

    @classmethod
    def for_directions(cls, directions: Sequence[str | None], *, wrong_way: int = 3, diagonal: int = 1,
                       via: int | Sequence[int] | None = None) -> "MoveCosts":
        """Multipliers by each layer's preferred direction ("horizontal", "vertical", or
        anything else for none): 1 along it, `wrong_way` across it (0 bans it), `diagonal`
        for the diagonals."""
        planar = tuple((1, wrong_way, diagonal) if d == "horizontal" else (wrong_way, 1, diagonal)
                       if d == "vertical" else (1, 1, diagonal) for d in directions)
        return cls(planar, tuple(via) if isinstance(via, (list, tuple)) else via)

    def tables(self, layers: int, via_cost: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, float]:
        """(inc_a, inc_b, ban, hmul, via_cost) of `kernels.weighted_search` for a grid of
        `layers` layers whose searcher's via cost is `via_cost`."""
        triples = (self.planar,) * layers if not isinstance(self.planar[0], tuple) else self.planar
        if len(triples) != layers:
            raise SearchError(f"costs.planar has {len(triples)} layer triples, the grid has {layers} layer(s)")
        if isinstance(self.via, tuple):
            if len(self.via) != max(layers - 1, 0):
                raise SearchError(f"costs.via has {len(self.via)} values, the grid has {max(layers - 1, 0)} "
                                  f"layer pair(s)")
            pair = self.via
        else:
            pair = (0 if self.via is None else self.via,) * max(layers - 1, 0)
        inc_a = np.zeros(layers * 10, dtype=np.int64)
        inc_b = np.zeros(layers * 10, dtype=np.int64)
        ban = np.zeros(layers, dtype=np.int64)
        for lay, (h, v, d) in enumerate(triples):
            for k, (m, to_b) in enumerate(((h, 0), (d, 1), (v, 0), (d, 1), (h, 0), (d, 1), (v, 0), (d, 1))):
                (inc_b if to_b else inc_a)[lay * 10 + k] = m
                if m == 0:
                    ban[lay] |= 1 << k
            if lay < layers - 1:
                inc_a[lay * 10 + 8] = pair[lay]
            if lay > 0:
                inc_a[lay * 10 + 9] = pair[lay - 1]
        used = [m for t in triples for m in t if m > 0]
        hmul = min(used) if used else 0
        return inc_a, inc_b, ban, hmul, (via_cost if self.via is None else 0.0)


UNIT_COSTS = MoveCosts()


def path_metrics(cells: np.ndarray) -> tuple[float, int]:
    """(planar length, via count) of a cell sequence, from the cells alone."""
    cells = np.asarray(cells)
    if len(cells) < 2:
        return 0.0, 0
    d = np.abs(np.diff(cells, axis=0))
    if cells.shape[1] == 3:
        vias = int(np.count_nonzero(d[:, 0]))
        d = d[:, 1:]
    else:
        vias = 0
    diag = int(np.count_nonzero((d[:, 0] == 1) & (d[:, 1] == 1)))
    orth = int(np.count_nonzero(d.sum(axis=1) == 1))
    return orth + diag * SQRT2, vias


class Searcher:
    """Many queries on one grid, with the scratch memory allocated once.

    `blocked` (and `forbidden`, once used) are writable views of the searcher's own padded
    arrays: changing them changes the grid for the next query (that is how the router
    turns routed wires into obstacles). The caller's arrays are copied, never modified.
    """

    def __init__(self, blocked: np.ndarray, *, corner_cutting: bool = False, via_cost: float = 1.0,
                 forbidden_moves: np.ndarray | None = None) -> None:
        blocked = np.asarray(blocked)
        if blocked.dtype != np.bool_:
            raise SearchError(f"blocked must be a bool array (True = blocked), got dtype {blocked.dtype}")
        if blocked.ndim not in (2, 3) or 0 in blocked.shape:
            raise SearchError(f"blocked must be a non-empty 2-D (rows, cols) or 3-D (layers, rows, cols) array, "
                              f"got shape {blocked.shape}")
        if isinstance(via_cost, bool) or not isinstance(via_cost, (int, float, np.integer, np.floating)) \
                or not (math.isfinite(via_cost) and 0 <= via_cost <= MAX_VIA_COST):
            raise SearchError(f"via_cost must be a number in 0..{MAX_VIA_COST:g}, got {via_cost!r}")
        self.ndim = blocked.ndim
        grid = blocked if blocked.ndim == 3 else blocked[None]
        self.shape = grid.shape  # (layers, rows, cols), unpadded
        L, R, C = self.shape
        self.padded_shape = np.array([L, R + 2, C + 2], dtype=np.int64)
        self._blocked = np.ones((L, R + 2, C + 2), dtype=np.bool_)
        self._blocked[:, 1:-1, 1:-1] = grid
        self._flat_blocked = self._blocked.reshape(-1)
        self.corner_cutting = bool(corner_cutting)
        self._via_cost = float(via_cost)
        self._forbidden: np.ndarray | None = None
        self._no_forbidden = np.zeros(1, dtype=np.uint16)
        if forbidden_moves is not None:
            fm = np.asarray(forbidden_moves)
            if fm.shape != blocked.shape:
                raise SearchError(f"forbidden_moves must have the shape of blocked {blocked.shape}, got {fm.shape}")
            if fm.dtype.kind not in "ui" or (fm.size and (fm.min() < 0 or fm.max() >= 1 << 10)):
                raise SearchError("forbidden_moves must be an unsigned integer array of move bits 0..9")
            self.forbidden[...] = fm if fm.ndim == 3 else fm[None]

        n = self._flat_blocked.size
        self._gen = 0
        # per node: mark = stamp + pred; rec = queue link + cost counters; A*'s back links.
        # All are written now (np.full): otherwise the first query to reach a region of a
        # large grid pays the page faults, and per-query time grows with the grid
        self._mark, self._rec = K.new_node_state(n)
        self._prv: np.ndarray | None = None  # A*'s back links, allocated by the first A* query
        self._no_prv = np.zeros(1, dtype=np.int32)
        self._pools: dict[int, np.ndarray] = {}  # ERA*/RA*: bucket chunk pools by bucket count
        self._heads: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}
        self._by_alg: list[tuple | None] = [None] * len(ALGORITHMS)  # _query_state by algorithm
        self._fast: list[tuple | None] = [None] * len(ALGORITHMS)  # _fast_state by algorithm
        self._rc = (R, C)
        self._fill = None  # K.path_fill's compiled entry
        self._state: dict[tuple[int, float], tuple] = {}  # per (algorithm, via_cost): buckets, prv, kernel
        self._one_start = np.zeros(1, dtype=np.int64)  # the start array of a single-start query
        # the weighted search's heap (grown when a query outgrows it), tables by MoveCosts
        self._heap = (np.empty(4096, dtype=np.float64), np.empty(4096, dtype=np.int64))
        self._wtables: dict[tuple, tuple] = {}
        self._no_penalty = np.zeros(1, dtype=np.uint8)

    @property
    def via_cost(self) -> float:
        """The cost of a layer change (fixed at construction: the queue is sized for it)."""
        return self._via_cost

    # the grid, as writable views -------------------------------------------------------
    @property
    def blocked(self) -> np.ndarray:
        """(layers, rows, cols) bool view of the grid (True = blocked)."""
        return self._blocked[:, 1:-1, 1:-1]

    @property
    def forbidden(self) -> np.ndarray:
        """(layers, rows, cols) uint16 view of the forbidden-move bits (allocated on first use)."""
        if self._forbidden is None:
            L, R, C = self.shape
            self._forbidden = np.zeros((L, R + 2, C + 2), dtype=np.uint16)
            self._flat_forbidden = self._forbidden.reshape(-1)
            self._fast = [None] * len(ALGORITHMS)  # their arguments hold the forbidden array
        return self._forbidden[:, 1:-1, 1:-1]

    def flat_index(self, cells: np.ndarray) -> np.ndarray:
        """Padded flat indices of (n, 3) layer/row/col cells."""
        L, R, C = self.shape
        cells = np.asarray(cells, dtype=np.int64)
        return (cells[:, 0] * (R + 2) + cells[:, 1] + 1) * (C + 2) + cells[:, 2] + 1

    # queries ------------------------------------------------------------------------------
    def _cells(self, value, name: str) -> np.ndarray:
        arr = np.asarray(value)
        if arr.dtype.kind not in "iu" or (
                not isinstance(value, np.ndarray)
                and any(isinstance(v, (bool, np.bool_)) for v in np.asarray(value, dtype=object).ravel())):
            raise SearchError(f"{name} must hold integer cell coordinates, got {value!r}")
        if arr.ndim == 1:
            arr = arr[None]
        if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] != self.ndim:
            want = "(row, col)" if self.ndim == 2 else "(layer, row, col)"
            raise SearchError(f"{name} must be a cell {want} or a sequence of them, got {value!r}")
        arr = arr.astype(np.int64)
        if self.ndim == 2:
            arr = np.concatenate([np.zeros((len(arr), 1), dtype=np.int64), arr], axis=1)
        def shown(i: int) -> tuple[int, ...]:
            return tuple(int(v) for v in arr[i, 3 - self.ndim:])

        outside = np.any((arr < 0) | (arr >= np.array(self.shape)), axis=1)
        if outside.any():
            raise SearchError(f"{name} {shown(int(np.argmax(outside)))} is outside the grid of shape "
                              f"{self.shape if self.ndim == 3 else self.shape[1:]}")
        blocked = self._blocked[arr[:, 0], arr[:, 1] + 1, arr[:, 2] + 1]
        if blocked.any():
            raise SearchError(f"{name} {shown(int(np.argmax(blocked)))} is a blocked cell")
        return arr

    def _fast_flat(self, value) -> int:
        """Padded flat index of one cell given as a tuple/list of ints or a 1-D integer array,
        if it is inside the grid and free; else -1 (then the general path validates it and
        raises the error)."""
        tv = type(value)
        if tv is tuple and self.ndim == 2 and len(value) == 2:  # (row, col) of plain ints: most calls
            r, c = value
            if type(r) is int and type(c) is int:
                R, C = self.shape[1], self.shape[2]
                if not (0 <= r < R and 0 <= c < C):
                    return -1
                f = (r + 1) * (C + 2) + c + 1
                return -1 if self._flat_blocked[f] else f
        if tv is np.ndarray:
            if value.ndim != 1 or value.dtype.kind not in "iu":
                return -1
            value = value.tolist()
        elif tv is not tuple and tv is not list:
            return -1
        L, R, C = self.shape
        if self.ndim == 2:
            if len(value) != 2:
                return -1
            r, c = value
            layer = 0
        else:
            if len(value) != 3:
                return -1
            layer, r, c = value
        for v in (layer, r, c):
            if type(v) is not int and not isinstance(v, np.integer):
                return -1
        if not (0 <= layer < L and 0 <= r < R and 0 <= c < C):
            return -1
        f = (int(layer) * (R + 2) + int(r) + 1) * (C + 2) + int(c) + 1
        if self._flat_blocked[f]:
            return -1
        return f

    def _start_flats(self, value) -> np.ndarray:
        """Padded flat indices of the start cells (validated; repeats are left to the kernel)."""
        arr = value
        if isinstance(arr, np.ndarray) and arr.dtype.kind in "iu" and arr.ndim == 2 and arr.shape[0] > 0 \
                and arr.shape[1] == self.ndim:
            flat, ok = K.flat_cells(np.ascontiguousarray(arr, dtype=np.int64), self.padded_shape,
                                    self._flat_blocked)
            if ok:
                return flat
        cells = self._cells(value, "start")  # raises the error, if any
        return self.flat_index(cells)

    def _query_state(self, alg: int) -> tuple:
        """(head, tail, tkey, gmask, prv) for algorithm alg, allocated once."""
        key = (alg, self.via_cost)
        st = self._state.get(key)
        if st is None:
            step = 4 * SQRT2 if alg == K.ALG_ASTAR else 2 * SQRT2
            window = max(step, self.via_cost if self.shape[0] > 1 else 0.0) + 1.0
            nb = K.n_buckets(window)
            if nb not in self._heads:
                # empty buckets: the kernel only re-empties the groups a query left non-empty
                self._heads[nb] = (np.full(nb, -1, dtype=np.int32), np.full(nb, -1, dtype=np.int32),
                                   np.empty(nb, dtype=np.float64),
                                   np.zeros(nb >> K.GROUP_SHIFT, dtype=np.uint64))
            if alg == K.ALG_ASTAR:
                if self._prv is None:
                    self._prv = np.full(self._mark.size, 0, dtype=np.int32)
                prv = self._prv
            else:
                # ERA*/RA*: the chunk pool of the queue entries (np.empty: only the chunks a
                # query uses are ever touched). Up to POOL_START int32 at first, enough for
                # every node of a grid up to about 490k nodes and for any ordinary frontier
                # on larger ones; `find` grows it if a query runs out (QUEUE_FULL)
                prv = self._pools.get(nb)
                if prv is None:
                    prv = self._pools[nb] = np.empty(min(K.pool_size(self._mark.size, nb), POOL_START),
                                                     dtype=np.int32)
            kernel = K.SEARCH[alg]
            if alg != K.ALG_ASTAR and self.shape[0] > 1 and not self.via_cost.is_integer():
                kernel = K.SEARCH_FLOAT[alg]  # integer buckets need an integer via cost
            st = self._state[key] = self._heads[nb] + (prv, kernel)
        self._by_alg[alg] = st
        return st

    def discovered(self, cells: np.ndarray) -> np.ndarray:
        """Whether each of the (n, 3) (or (n, 2)) cells was reached by the last query. After a
        query that ended `unreachable`, that is exactly the start's part of the free grid."""
        cells = np.asarray(cells, dtype=np.int64)
        if self.ndim == 2:
            cells = np.concatenate([np.zeros((len(cells), 1), dtype=np.int64), cells], axis=1)
        return (self._mark[self.flat_index(cells)] >> K.MARK_SHIFT) == self._gen

    def find(self, start, goal, *, algorithm: str = "era", max_expansions: int = 0,
             cleanup: bool = False, costs: MoveCosts | None = None, penalty: np.ndarray | None = None) -> Path:
        """Path from `start` (a cell, or a sequence of cells: the path leaves from whichever
        suits) to `goal`. Unreachable goals give `found=False`. `cleanup=True` shortens the
        found path with `era_route.cleanup` (same end nodes, never costlier); the length,
        vias and cost are then the cleaned path's, `expanded` the search's alone.
        `max_expansions` bounds, and `expanded` counts, the query's whole work, including a
        run that was aborted and run again: with ERA*/RA*, one that outgrew the entry pool
        (QUEUE_FULL: again with a larger one) or whose keys outgrew the integer buckets
        (RANGE: again with float ones); with the weighted search, one that outgrew its heap
        (HEAP_FULL: again with one twice the size). A rerun may expand only what the aborted
        runs left of the limit.

        `algorithm="weighted"` / `"weighted-dijkstra"` take `costs` (a `MoveCosts`, default unit
        costs) and `penalty` (an integer array of the grid's shape, added on entering a
        node), and `goal` may then be a sequence of cells (the path ends at whichever is
        cheapest); `cost` is then the weighted cost."""
        alg = ALGORITHMS.get(algorithm)
        if alg is None:
            if algorithm in WEIGHTED_ALGORITHMS:
                return self._find_weighted(start, goal, algorithm, max_expansions, cleanup, costs, penalty)
            raise SearchError(f"algorithm must be one of "
                              f"{', '.join(sorted(ALGORITHMS) + list(WEIGHTED_ALGORITHMS))}, got {algorithm!r}")
        if costs is not None or penalty is not None:
            raise SearchError(f"costs and penalty need algorithm 'weighted' or 'weighted-dijkstra', got {algorithm!r}")
        # fast path: (row, col) tuples of plain ints on a 2-D grid, inside it (whether the
        # cells are free is tested by the kernel call, K.find_era & co.); anything else, or
        # any invalid cell, goes through the general validation
        f = -1
        if type(start) is tuple and type(goal) is tuple and len(start) == 2 and len(goal) == 2 and self.ndim == 2:
            r, c = start
            r2, c2 = goal
            if type(r) is int and type(c) is int and type(r2) is int and type(c2) is int:
                R, C = self._rc
                if 0 <= r < R and 0 <= c < C and 0 <= r2 < R and 0 <= c2 < C:
                    f = (r + 1) * (C + 2) + c + 1
                    goal_flat = (r2 + 1) * (C + 2) + c2 + 1
        if f >= 0:
            starts = self._one_start
            starts[0] = f
        else:
            starts, goal_flat = self._endpoints(start, goal)
        if (type(max_expansions) is not int or max_expansions < 0) and (
                isinstance(max_expansions, (bool, np.bool_)) or not isinstance(max_expansions, (int, np.integer))
                or max_expansions < 0):
            raise SearchError(f"max_expansions must be an int >= 0 (0 = no limit), got {max_expansions!r}")

        fused, const = self._fast[alg] or self._fast_state(alg)
        if fused is None or cleanup:
            if f >= 0 and (self._flat_blocked[f] or self._flat_blocked[goal_flat]):
                self._endpoints(start, goal)  # raises the error
            return self._find_runs(alg, algorithm, starts, goal_flat, max_expansions, cleanup)
        last = self._gen
        if last + 1 >= K.GEN_LIMIT:
            self._next_gen()  # the stamps start over (every mark cleared)
            last = 0
        gen = self._gen = last + 1
        status, expanded, count, orth, diag, vias = fused(
            goal_flat, max_expansions if type(max_expansions) is int else int(max_expansions), gen,
            self.corner_cutting, starts, *const)
        if status == K.FOUND:
            cells = _empty((count, self.ndim), _I64)
            self._fill(self._mark, goal_flat, self.padded_shape, cells)
            length = orth + diag * SQRT2  # as path_metrics computes it from the cells
            return _new_path(True, cells, length, vias, length + vias * self._via_cost, expanded, algorithm, "found")
        if status == K.NOT_FOUND or status == K.LIMIT:
            return _new_path(False, _empty((0, self.ndim), _I64), 0.0, 0, 0.0, expanded, algorithm,
                             "limit" if status == K.LIMIT else "unreachable")
        if status == K.BLOCKED:  # nothing searched: the query stamp is the last query's again
            self._gen = last
            self._endpoints(start, goal)  # raises the error
            raise AssertionError("a blocked start or goal passed the validation")
        # RANGE or QUEUE_FULL: this run's work counts, the query runs again
        return self._find_runs(alg, algorithm, starts, goal_flat, max_expansions, cleanup, (status, expanded))

    def _endpoints(self, start, goal) -> tuple[np.ndarray, int]:
        """(padded flat indices of the starts, of the goal), validated (raises SearchError)."""
        f = self._fast_flat(start)
        if f >= 0:
            starts = self._one_start
            starts[0] = f
        else:
            starts = self._start_flats(start)
        goal_flat = self._fast_flat(goal)
        if goal_flat < 0:
            goal_cell = self._cells(goal, "goal")
            if len(goal_cell) != 1:
                raise SearchError("goal must be a single cell")
            goal_flat = int(self.flat_index(goal_cell)[0])
        return starts, goal_flat

    def _fast_state(self, alg: int) -> tuple:
        """(K.find_era & co. for alg's kernel or None, the arguments after the per-query ones)."""
        head, tail, tkey, gmask, prv, kernel = self._by_alg[alg] or self._query_state(alg)
        forb = self._no_forbidden if self._forbidden is None else self._flat_forbidden
        const = (self._flat_blocked, forb, self.padded_shape, self._via_cost, self._mark, self._rec, prv,
                 head, tail, tkey, gmask, K.INC_P_CODE, K.INC_Q_CODE, K.LOW_BIT)
        fused = K.FIND.get(kernel)
        if fused is not None:
            fused = _entry_point(fused, (0, 0, 1, self.corner_cutting, self._one_start) + const)
            if self._fill is None:
                self._fill = _entry_point(K.path_fill, (self._mark, 0, self.padded_shape, _empty((1, self.ndim), _I64)))
        st = self._fast[alg] = (fused, const)
        return st

    def _find_runs(self, alg: int, algorithm: str, starts: np.ndarray, goal_flat: int, max_expansions: int,
                   cleanup: bool, aborted: tuple[int, int] | None = None) -> Path:
        """`find` with the kernel and `path_cells` (or the clean-up) called apart; `aborted`:
        (status, expanded) of a first run that ended RANGE or QUEUE_FULL."""
        head, tail, tkey, gmask, prv, kernel = self._by_alg[alg] or self._query_state(alg)
        forb = self._no_forbidden if self._forbidden is None else self._flat_forbidden
        cap = int(max_expansions)
        spent = 0  # expansions of the runs that outgrew the entry pool: work done all the same
        if aborted is None:
            self._next_gen()
            status, expanded, _pushed = kernel(
                self._flat_blocked, forb, self.padded_shape, self.corner_cutting, self._via_cost,
                starts, goal_flat, cap,
                self._gen, self._mark, self._rec, prv, head, tail, tkey, gmask,
                K.INC_P_CODE, K.INC_Q_CODE, K.LOW_BIT)
        else:
            status, expanded = aborted
        while True:
            if status == K.RANGE:  # a key too large for integer buckets: the same query with float ones
                kernel = K.SEARCH_FLOAT[alg]
            elif status == K.QUEUE_FULL:  # the queue outgrew the entry pool: grow it, run again
                prv = self._grow_pool(head.shape[0])
            else:
                break
            spent += expanded  # the aborted run's work: counted in `expanded` and against max_expansions
            if cap:
                cap = int(max_expansions) - spent
                if cap <= 0:  # the limit used up by the aborted runs (a cap of 0 means none)
                    status, expanded = K.LIMIT, 0
                    break
            self._next_gen()
            status, expanded, _pushed = kernel(
                self._flat_blocked, forb, self.padded_shape, self.corner_cutting, self._via_cost,
                starts, goal_flat, cap,
                self._gen, self._mark, self._rec, prv, head, tail, tkey, gmask,
                K.INC_P_CODE, K.INC_Q_CODE, K.LOW_BIT)
        expanded += spent
        if status != K.FOUND:
            return _new_path(False, np.empty((0, self.ndim), dtype=np.int64), 0.0, 0, 0.0, expanded,
                             algorithm, "limit" if status == K.LIMIT else "unreachable")
        if cleanup:
            _code, cells, orth, diag, vias = CL.run_cleanup(self, None, goal_flat)
        else:
            cells, orth, diag, vias = K.path_cells(self._mark, goal_flat, self.padded_shape, self.ndim)
        length = orth + diag * SQRT2  # as path_metrics computes it from the cells
        return _new_path(True, cells, length, vias, length + vias * self._via_cost, expanded, algorithm, "found")

    def _grow_pool(self, nb: int) -> np.ndarray:
        """The ERA*/RA* entry pool for nb buckets, 4x larger (at most `kernels.pool_size`,
        which never runs out); the query states that hold it are renewed."""
        old = self._pools[nb]
        new = self._pools[nb] = np.empty(min(K.pool_size(self._mark.size, nb), 4 * old.size), dtype=np.int32)
        for key, st in list(self._state.items()):
            if st[4] is old:
                self._state[key] = st[:4] + (new,) + st[5:]
        self._by_alg = [None if st is not None and st[4] is old else st for st in self._by_alg]
        self._fast = [None] * len(ALGORITHMS)
        return new

    def _next_gen(self) -> None:
        """A fresh query stamp (every node then counts as undiscovered)."""
        self._gen += 1
        if self._gen >= K.GEN_LIMIT:
            self._mark[:] = 0
            self._gen = 1

    def _goal_flats(self, goal) -> tuple[np.ndarray, np.ndarray]:
        """(sorted unique padded flat indices, padded bounding box r0, r1, c0, c1) of the goal
        cells (validated)."""
        R2, C2 = self.shape[1] + 2, self.shape[2] + 2
        f = self._fast_flat(goal)
        if f >= 0:
            t = f % (R2 * C2)
            r, c = divmod(t, C2)
            return np.array([f], dtype=np.int64), np.array([r, r, c, c], dtype=np.int64)
        cells = self._cells(goal, "goal")
        flats = np.unique(self.flat_index(cells))
        r, c = cells[:, 1] + 1, cells[:, 2] + 1
        return flats, np.array([r.min(), r.max(), c.min(), c.max()], dtype=np.int64)

    def _penalty_flat(self, penalty) -> np.ndarray:
        """The caller's penalty array as a flat C-ordered view (a copy only if it is not
        contiguous), checked for type and shape; its values are checked by the kernel."""
        want = self.shape if self.ndim == 3 else self.shape[1:]
        if not isinstance(penalty, np.ndarray) or penalty.dtype not in PENALTY_DTYPES:
            got = f"dtype {penalty.dtype}" if isinstance(penalty, np.ndarray) else type(penalty).__name__
            raise SearchError(f"penalty must be a uint8, uint16 or int32 array of shape {want}, got {got}")
        if penalty.shape != want:
            raise SearchError(f"penalty must have the grid's shape {want}, got {penalty.shape}")
        return np.ascontiguousarray(penalty).reshape(-1)

    def _find_weighted(self, start, goal, algorithm, max_expansions, cleanup, costs, penalty) -> Path:
        """`find` for the weighted algorithms (see `find`)."""
        if cleanup:
            raise SearchError("cleanup applies to unit costs only: not with algorithm " + repr(algorithm))
        if self._mark.size > K.NODE_MASK:
            raise SearchError(f"the weighted search takes grids of up to {K.NODE_MASK} nodes (padded), "
                              f"got {self._mark.size}")
        if costs is None:
            costs = UNIT_COSTS
        elif not isinstance(costs, MoveCosts):
            raise SearchError(f"costs must be a MoveCosts, got {type(costs).__name__}")
        key = (costs, self._via_cost)
        tables = self._wtables.get(key)
        if tables is None:
            tables = costs.tables(self.shape[0], self._via_cost)
            if len(self._wtables) > 16:
                self._wtables.clear()
            self._wtables[key] = tables
        inc_a, inc_b, ban, hmul, via_cost = tables
        if algorithm == "weighted-dijkstra":
            hmul = 0
        f = self._fast_flat(start)
        if f >= 0:
            starts = self._one_start
            starts[0] = f
        else:
            starts = self._start_flats(start)
        goals, gbox = self._goal_flats(goal)
        if isinstance(max_expansions, (bool, np.bool_)) or not isinstance(max_expansions, (int, np.integer)) \
                or max_expansions < 0:
            raise SearchError(f"max_expansions must be an int >= 0 (0 = no limit), got {max_expansions!r}")
        pen = self._no_penalty if penalty is None else self._penalty_flat(penalty)
        forb = self._no_forbidden if self._forbidden is None else self._flat_forbidden
        cap = int(max_expansions)
        spent = 0  # expansions of the runs that outgrew the heap: work done all the same
        while True:
            self._next_gen()
            hkey, hval = self._heap
            status, expanded, _pushed, node = K.weighted_search(
                self._flat_blocked, forb, self.padded_shape, self.corner_cutting, via_cost, starts, goals, gbox,
                hmul, inc_a, inc_b, ban, pen, penalty is not None, cap,
                self._gen, self._mark, self._rec, hkey, hval, K.LOW_BIT)
            if status != K.HEAP_FULL:
                break
            n = 2 * len(hkey)  # the open list outgrew the heap: double it, run the query again
            self._heap = (np.empty(n, dtype=np.float64), np.empty(n, dtype=np.int64))
            spent += expanded  # counted in `expanded` and against max_expansions
            if cap:
                cap = int(max_expansions) - spent
                if cap <= 0:  # the limit used up by the aborted runs (a cap of 0 means none)
                    status, expanded = K.LIMIT, 0
                    break
        expanded += spent
        if status == K.BAD_PENALTY:
            cell = self._unpadded(node)
            raise SearchError(f"penalty must be >= 0, got {int(pen[self._unpadded_flat(node)])} at cell {cell}")
        if status == K.OVERFLOW:
            raise SearchError(f"path costs grow above {K.KEY_LIMIT:.0f} (at cell {self._unpadded(node)}), "
                              f"where they could no longer be compared exactly: lower the multipliers or "
                              f"penalties")
        if status != K.FOUND:
            return _new_path(False, np.empty((0, self.ndim), dtype=np.int64), 0.0, 0, 0.0, expanded,
                             algorithm, "limit" if status == K.LIMIT else "unreachable")
        cells, orth, diag, vias = K.path_cells(self._mark, node, self.padded_shape, self.ndim)
        a, b, v = (int(x) for x in self._rec[node, K.F_P:K.F_V + 1])
        cost = (a + v * via_cost) + b * SQRT2  # as the kernel's key
        return _new_path(True, cells, orth + diag * SQRT2, vias, cost, expanded, algorithm, "found")

    def _unpadded(self, node: int) -> tuple[int, ...]:
        """The cell of padded flat index node, as the caller writes it."""
        _, R, C = self.shape
        layer, t = divmod(int(node), (R + 2) * (C + 2))
        r, c = divmod(t, C + 2)
        return (layer, r - 1, c - 1) if self.ndim == 3 else (r - 1, c - 1)

    def _unpadded_flat(self, node: int) -> int:
        _, R, C = self.shape
        cell = self._unpadded(node)
        layer, r, c = cell if len(cell) == 3 else (0,) + cell
        return (layer * R + r) * C + c


def find_path(blocked: np.ndarray, start: Sequence[int] | np.ndarray, goal: Sequence[int] | np.ndarray, *,
              algorithm: str = "era", corner_cutting: bool = False, via_cost: float = 1.0,
              forbidden_moves: np.ndarray | None = None, max_expansions: int = 0,
              cleanup: bool = False, costs: MoveCosts | None = None, penalty: np.ndarray | None = None) -> Path:
    """One query; for many queries on one grid use a `Searcher`. `costs` and `penalty`: see
    `Searcher.find` (weighted algorithms only).

    Without `forbidden_moves`, each thread keeps the `Searcher` of its last call: a later
    call on a grid of the same shape and options copies the grid into it (so changing the
    array in place between calls is safe) instead of allocating a new workspace."""
    if algorithm not in ALGORITHMS and algorithm not in WEIGHTED_ALGORITHMS:
        raise SearchError(f"algorithm must be one of "
                          f"{', '.join(sorted(ALGORITHMS) + list(WEIGHTED_ALGORITHMS))}, got {algorithm!r}")
    s = _cached_searcher(blocked, corner_cutting, via_cost) if forbidden_moves is None else None
    if s is None:
        s = Searcher(blocked, corner_cutting=corner_cutting, via_cost=via_cost, forbidden_moves=forbidden_moves)
    return s.find(start, goal, algorithm=algorithm, max_expansions=max_expansions, cleanup=cleanup,
                  costs=costs, penalty=penalty)


_local = threading.local()  # find_path's Searcher of the last call, one per thread


def _cached_searcher(blocked, corner_cutting, via_cost) -> Searcher | None:
    """The calling thread's cached Searcher, synced to `blocked`, or a new one cached in its
    place; None when the arguments are not plain valid ones (then `Searcher` reports)."""
    if type(blocked) is not np.ndarray or blocked.dtype != np.bool_ or blocked.ndim not in (2, 3) \
            or 0 in blocked.shape:
        return None
    if isinstance(via_cost, bool) or not isinstance(via_cost, (int, float, np.integer, np.floating)) \
            or not (math.isfinite(via_cost) and 0 <= via_cost <= MAX_VIA_COST):
        return None
    key = (blocked.shape, bool(corner_cutting), float(via_cost))
    s = getattr(_local, "searcher", None)
    if s is not None and s._find_path_key == key:
        # copy the caller's grid in: a plain row-by-row copy (~10 us for 512x512, 30 us for
        # 1024x1024) is cheaper than comparing it with the last one, and always right
        s._blocked[:, 1:-1, 1:-1] = blocked if blocked.ndim == 3 else blocked[None]
        return s
    _local.searcher = None  # release the old workspace before allocating the new one
    s = Searcher(blocked, corner_cutting=corner_cutting, via_cost=via_cost)
    s._find_path_key = key
    _local.searcher = s
    return s


def clear_find_path_cache() -> None:
    """Drop the calling thread's cached `find_path` workspace (about 21 bytes per node)."""
    _local.searcher = None


def warmup() -> None:
    """Compile (or load from cache) the kernels on a tiny grid."""
    g = np.zeros((2, 3, 3), dtype=np.bool_)
    s = Searcher(g, via_cost=1.0)
    several = np.array([[0, 0, 0], [1, 0, 2]], dtype=np.int64)  # as the router passes a tree
    for alg in ALGORITHMS:
        s.find((0, 0, 0), (1, 2, 2), algorithm=alg)
        s.find(several, (1, 2, 2), algorithm=alg)
    s.find(several, (1, 2, 2), algorithm="weighted")
    frac = Searcher(g, via_cost=1.5)  # a fractional via cost: ERA*/RA* with float buckets
    for alg in ("era", "ra"):
        frac.find(several, (1, 2, 2), algorithm=alg)
    CL.warmup()
