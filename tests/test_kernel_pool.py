"""The ERA*/RA* queue of chunked entries (`kernels._cpush`, the pool grown by `Searcher.find`):
the in-bucket order against a stable sort, the whole kernel's order (expansions, pushes,
path) against a plain-Python ERA*/RA* with a heap and exact keys, and a pool that starts
too small and is grown.
"""

from __future__ import annotations

import heapq
import math

import numpy as np
import pytest

from era_route import kernels as K
from era_route import search as S
from era_route.search import Searcher


def _bucket_entries(pool, head, tail, s):
    """The entries of bucket s in queue order, walking its chunks."""
    out = []
    j = head[s]
    t = tail[s]
    while j != t:
        out.append(tuple(int(x) for x in pool[j * K.ENTRY:(j + 1) * K.ENTRY]))
        j += 1
        if (j & K.CHUNK_LAST) == K.CHUNK_LAST and j != t:
            j = int(pool[j * K.ENTRY]) << K.CHUNK_SHIFT
    return out


@pytest.mark.parametrize("seed", range(6))
def test_cpush_keeps_key_order_with_fifo_ties(seed):
    """Entries pushed into one bucket in random key order (with repeats) come out sorted by
    key, ties in push order, across chunk boundaries; a second bucket stays separate."""
    rng = np.random.default_rng(seed)
    nb = 64
    head = np.full(nb, -1, dtype=np.int32)
    tail = np.full(nb, -1, dtype=np.int32)
    tkey = np.empty(nb, dtype=np.float64)
    gmask = np.zeros(1, dtype=np.uint64)
    pool = np.empty(K.pool_size(2000, nb), dtype=np.int32)
    pool[0] = -1
    pool[1] = 1
    n = int(rng.integers(1, 120))
    pq = [(int(rng.integers(0, 6)), int(rng.integers(0, 6))) for _ in range(n)]
    ref = {3: [], 9: []}
    for i, (p, q) in enumerate(pq):
        s = 3 if rng.random() < 0.8 else 9
        key = p + q * math.sqrt(2.0)
        ok = K._cpush(1000 + i, p, q, 0, 0, i, 2 * i, 7, key, s, pool, head, tail, tkey, gmask,
                      True, 1.0, 0, 0, 1, 1, 1.0, 1.0)
        assert ok
        ref[s].append((key, i))
    for s, items in ref.items():
        got = _bucket_entries(pool, head, tail, s)
        want = sorted(items, key=lambda x: x[0])  # stable: ties in push order
        assert [g[0] - 1000 for g in got] == [i for _k, i in want]
        for g in got:  # every field moved with its entry
            i = g[0] - 1000
            assert g[1:] == (pq[i][0], pq[i][1], 0, 0, i, 2 * i, 7)
        assert bool(gmask[0] >> np.uint64(s) & np.uint64(1)) == bool(items)


def _reference(blocked: np.ndarray, start, goal, era: bool, corner_cutting: bool):
    """ERA* (era) or RA* on a 2-D grid in plain Python: a heap ordered by the exact key
    P + q*sqrt(2) (compared by integers) and then push order, nodes discovered once, moves in
    increasing order; the kernel's contract. Returns (status, expanded, pushed, cells)."""
    R, C = blocked.shape

    def less(a, b):  # exact (P1 + q1 r2) < (P2 + q2 r2)
        x, y = a[0] - b[0], a[1] - b[1]  # sign of x + y*sqrt(2)
        if x >= 0 and y >= 0:
            return False
        if x <= 0 and y <= 0:
            return x < 0 or y < 0
        d = x * x - 2 * y * y
        return d < 0 if x > 0 else d > 0

    class Item:
        __slots__ = ("key", "seq", "cell", "p", "q")

        def __init__(self, key, seq, cell, p, q):
            self.key, self.seq, self.cell, self.p, self.q = key, seq, cell, p, q

        def __lt__(self, o):
            if self.key != o.key:
                return less(self.key, o.key)
            return self.seq < o.seq

    def h(cell):
        a, b = abs(goal[1] - cell[1]), abs(goal[0] - cell[0])
        lo = min(a, b)
        return max(a, b) - lo, lo

    def free(r, c):
        return 0 <= r < R and 0 <= c < C and not blocked[r, c]

    pred = {start: None}
    if start == goal:
        return K.FOUND, 0, 0, [start]
    hp, hq = h(start)
    heap = [Item((hp, hq), 0, start, hp if era else 0, hq if era else 0)]
    seq = 1
    expanded = pushed = 0
    while heap:
        it = heapq.heappop(heap)
        r, c = it.cell
        expanded += 1
        moves = 0
        for k in range(8):
            moves |= int(free(r + int(K.DR[k]), c + int(K.DC[k]))) << k
        if not corner_cutting:
            moves = K._no_corner_cutting(moves)
        code = K._era_code(goal[1] - c, goal[0] - r)
        for k in range(8):
            if not moves >> k & 1:
                continue
            cell = (r + int(K.DR[k]), c + int(K.DC[k]))
            if cell in pred:
                continue
            if era:
                p2 = it.p + int(K.INC_P_CODE[code, k])
                q2 = it.q + int(K.INC_Q_CODE[code, k])
                key = (p2, q2)
            else:
                p2, q2 = it.p + (k % 2 == 0), it.q + (k % 2 == 1)
                hp, hq = h(cell)
                key = (p2 + hp, q2 + hq)
            pred[cell] = it.cell
            if cell == goal:
                path = [cell]
                while pred[path[-1]] is not None:
                    path.append(pred[path[-1]])
                return K.FOUND, expanded, pushed + 1, path[::-1]
            pushed += 1
            heapq.heappush(heap, Item(key, seq, cell, p2, q2))
            seq += 1
    return K.NOT_FOUND, expanded, pushed, None


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("alg", [K.ALG_ERA, K.ALG_RA])
def test_kernel_order_equals_plain_python(seed, alg):
    rng = np.random.default_rng(100 + seed)
    R, C = int(rng.integers(5, 40)), int(rng.integers(5, 40))
    g = rng.random((R, C)) < rng.uniform(0.0, 0.35)
    cc = bool(seed % 2)
    srch = Searcher(g, corner_cutting=cc)
    free = np.argwhere(~g)
    if len(free) < 2:
        return
    for _ in range(5):
        s, t = (tuple(int(x) for x in free[i]) for i in rng.choice(len(free), 2, replace=False))
        head, tail, tkey, gmask, pool, kern = srch._query_state(alg)
        srch._next_gen()
        fs, fg = srch._fast_flat(s), srch._fast_flat(t)
        st, ex, pu = kern(srch._flat_blocked, srch._no_forbidden, srch.padded_shape, cc, 1.0,
                          np.array([fs], dtype=np.int64), fg, 0, srch._gen, srch._mark, srch._rec, pool,
                          head, tail, tkey, gmask, K.INC_P_CODE, K.INC_Q_CODE, K.LOW_BIT)
        rst, rex, rpu, rcells = _reference(g, s, t, alg == K.ALG_ERA, cc)
        assert (int(st), int(ex), int(pu)) == (rst, rex, rpu)
        if st == K.FOUND:
            cells = K.path_cells(srch._mark, fg, srch.padded_shape, 2)[0]
            assert [tuple(x) for x in cells.tolist()] == [tuple(x) for x in rcells]


def _pool_grid() -> np.ndarray:
    rng = np.random.default_rng(7)
    g = rng.random((70, 90)) < 0.15
    g[0, 0] = g[-1, -1] = g[35, 45] = False
    return g


def test_pool_that_starts_small_is_grown(monkeypatch):
    """A pool of one chunk overflows on the first query; find grows it and reruns the query:
    the same paths as with the full pool (`expanded` also counts the aborted runs: see
    test_grown_pool_counts_the_aborted_runs)."""
    g = _pool_grid()
    full = Searcher(g)
    monkeypatch.setattr(S, "POOL_START", 2 * K.CHUNK * K.ENTRY)
    small = Searcher(g)
    for alg in ("era", "ra"):
        for s, t in (((0, 0), (69, 89)), ((35, 45), (0, 0)), ((69, 89), (35, 45))):
            a, b = full.find(s, t, algorithm=alg), small.find(s, t, algorithm=alg)
            assert (a.found, a.length) == (b.found, b.length)
            assert b.expanded >= a.expanded
            np.testing.assert_array_equal(a.cells, b.cells)
    assert all(p.size > 2 * K.CHUNK * K.ENTRY for p in small._pools.values())


@pytest.mark.parametrize("alg", ["era", "ra"])
def test_grown_pool_counts_the_aborted_runs(monkeypatch, alg):
    """The expansions of a run that ends QUEUE_FULL are work done: `find` reports them in
    `expanded` and counts them against `max_expansions` (the rerun gets what is left), so a
    caller's work limit (the router's `work_left`) is never overrun. The kernel runs are
    recorded by wrapping the kernel."""
    g = _pool_grid()
    s, t = (0, 0), (69, 89)
    ref = Searcher(g).find(s, t, algorithm=alg)
    assert ref.found and ref.expanded > 100
    kernel = K.SEARCH[S.ALGORITHMS[alg]]
    runs = []  # (status, expanded, max_expansions) of each kernel run

    def recorded(*args):
        out = kernel(*args)
        runs.append((int(out[0]), int(out[1]), int(args[7])))
        return out

    monkeypatch.setitem(K.SEARCH, S.ALGORITHMS[alg], recorded)
    monkeypatch.setattr(S, "POOL_START", 2 * K.CHUNK * K.ENTRY)

    # no limit: the same path, and every run's expansions counted
    got = Searcher(g).find(s, t, algorithm=alg)
    aborted = [e for st, e, _ in runs[:-1]]
    assert len(runs) >= 2 and all(st == K.QUEUE_FULL for st, _, _ in runs[:-1]) and sum(aborted) > 0
    assert runs[-1][:2] == (K.FOUND, ref.expanded)
    assert got.expanded == ref.expanded + sum(aborted)
    np.testing.assert_array_equal(got.cells, ref.cells)
    assert got.cost == ref.cost

    # a limit below the query's work: all runs together stop at the kernel's cap + 1
    cap = sum(aborted) + ref.expanded // 2
    runs.clear()
    lim = Searcher(g).find(s, t, algorithm=alg, max_expansions=cap)
    assert lim.status == "limit" and not lim.found
    assert lim.expanded == sum(e for _, e, _ in runs) == cap + 1
    left = cap
    for st, e, m in runs:  # each run may expand only what the runs before it left
        assert m == left
        left -= e

    # a limit that the aborted runs use up exactly: no run with the kernel's "0 = no limit"
    cap = sum(aborted)
    runs.clear()
    lim = Searcher(g).find(s, t, algorithm=alg, max_expansions=cap)
    assert lim.status == "limit" and lim.expanded == cap
    assert [st for st, _, _ in runs] == [K.QUEUE_FULL] * len(aborted) and all(m > 0 for _, _, m in runs)
