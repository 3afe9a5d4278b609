"""ERA*/RA* with integer buckets (`kernels.SEARCH`) against the same kernels with float buckets
(`kernels.SEARCH_FLOAT`: the queue of before issue 14 item 2, line for line): identical status,
expansions, pushes and paths, on random grids, MovingAI maps and keys past IKEY_LIMIT (the
fallback). The integer bucket itself is checked against exact integer arithmetic.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path as FsPath

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from era_route import kernels as K
from era_route.search import Searcher

ROOT = FsPath(__file__).resolve().parents[1]
MOVINGAI = ROOT.parent / "shared" / "benchmarks" / "movingai"


def _buckets(srch: Searcher, alg: int):
    """Fresh bucket arrays and prv for alg on srch (as `Searcher._query_state` makes them)."""
    head, tail, tkey, gmask, prv, _k = srch._query_state(alg)
    return (np.full_like(head, -1), np.full_like(tail, -1), np.empty_like(tkey), np.zeros_like(gmask)), prv


def _run(kernel, srch: Searcher, buckets, prv, starts, goal, max_exp=0):
    """One query with `kernel` on srch's grid: (status, expanded, pushed, path cells or None)."""
    srch._next_gen()
    forb = srch._no_forbidden if srch._forbidden is None else srch._flat_forbidden
    status, expanded, pushed = kernel(
        srch._flat_blocked, forb, srch.padded_shape, srch.corner_cutting, srch.via_cost, starts, goal,
        max_exp, srch._gen, srch._mark, srch._rec, prv, *buckets, K.INC_P_CODE, K.INC_Q_CODE, K.LOW_BIT)
    cells = K.path_cells(srch._mark, goal, srch.padded_shape, 3)[0] if status == K.FOUND else None
    return int(status), int(expanded), int(pushed), cells


def _same(srch: Searcher, alg: int, starts: np.ndarray, goal: int, max_exp: int = 0) -> tuple:
    """Run alg with integer and with float buckets (separate bucket arrays, each reused across
    calls as a Searcher does) and assert identical results; returns the integer one's."""
    cache = srch.__dict__.setdefault("_test_buckets", {})
    if alg not in cache:
        cache[alg] = (_buckets(srch, alg), _buckets(srch, alg))
    (bi, prv), (bf, _) = cache[alg]
    a = _run(K.SEARCH[alg], srch, bi, prv, starts, goal, max_exp)
    b = _run(K.SEARCH_FLOAT[alg], srch, bf, prv, starts, goal, max_exp)
    assert a[:3] == b[:3]
    assert (a[3] is None) == (b[3] is None)
    if a[3] is not None:
        np.testing.assert_array_equal(a[3], b[3])
    return a


# --- the bucket function ------------------------------------------------------------------

def _exact_cmp(P1: int, q1: int, P2: int, q2: int) -> int:
    """sign((P1 + q1*sqrt2) - (P2 + q2*sqrt2)), exactly."""
    a, b = P1 - P2, q1 - q2  # sign of a + b*sqrt(2)
    if a >= 0 and b >= 0:
        return int(a > 0 or b > 0)
    if a <= 0 and b <= 0:
        return -1
    s = a * a - 2 * b * b  # |a| vs |b|*sqrt(2)
    return (1 if s > 0 else -1) if a > 0 else (1 if s < 0 else -1)


def _exact_floor(P: int, q: int) -> int:
    """floor(BUCKET_SCALE * (P + q*sqrt2)), exactly."""
    scale = int(K.BUCKET_SCALE)
    return scale * P + math.isqrt(2 * (scale * q) ** 2)


def test_ibucket_is_monotone_on_near_ties():
    """Pairs of keys closer than a bucket (from the convergents of sqrt(2), the closest there
    are) up to IKEY_LIMIT: the integer bucket is within one of the exact floor and never
    orders two keys against their exact order."""
    rng = np.random.default_rng(5)
    pell = [(1, 1), (3, 2), (7, 5), (17, 12), (41, 29), (99, 70), (239, 169), (577, 408), (1393, 985),
            (3363, 2378), (8119, 5741), (19601, 13860), (47321, 33461), (114243, 80782), (275807, 195025)]
    lim = K.IKEY_LIMIT
    checked = 0
    for _ in range(3000):
        a, b = pell[rng.integers(len(pell))]
        P1 = int(rng.integers(0, lim))
        q1 = int(rng.integers(0, lim))
        for dP, dq in ((a, -b), (-a, b), (2 * b, -a), (-2 * b, a), (0, 0), (1, 0), (0, 1)):  # a ~ b*sqrt2
            P2, q2 = P1 + dP, q1 + dq
            if not (0 <= P2 < lim and 0 <= q2 < lim):
                continue
            b1 = int(K._ibucket(np.int64(P1), np.int64(q1)))
            b2 = int(K._ibucket(np.int64(P2), np.int64(q2)))
            assert abs(b1 - _exact_floor(P1, q1)) <= 1 and abs(b2 - _exact_floor(P2, q2)) <= 1
            c = _exact_cmp(P1, q1, P2, q2)
            assert (c < 0 and b1 <= b2) or (c > 0 and b1 >= b2) or (c == 0 and b1 == b2)
            checked += 1
    assert checked > 10000
    top = lim - 1  # the largest keys allowed: the fixed-point product does not overflow
    assert int(K._ibucket(np.int64(top), np.int64(top))) == _exact_floor(top, top) or \
        abs(int(K._ibucket(np.int64(top), np.int64(top))) - _exact_floor(top, top)) <= 1


# --- random grids ---------------------------------------------------------------------------

@st.composite
def grids(draw):
    three = draw(st.booleans())
    shape = (draw(st.integers(2, 3)) if three else 1, draw(st.integers(1, 30)), draw(st.integers(1, 30)))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    blocked = rng.random(shape) < draw(st.sampled_from([0.0, 0.1, 0.25, 0.4]))
    forb = None
    if draw(st.booleans()):
        bits = rng.random(shape + (10,)) < 0.15
        forb = (bits * (1 << np.arange(10))).sum(axis=-1).astype(np.uint16)
    via = float(draw(st.sampled_from([0, 1, 2, 3, 7, 1000]))) if three else 1.0
    free = np.argwhere(~blocked)
    if len(free) < 2:
        blocked[...] = False
        free = np.argwhere(~blocked)
    n_starts = draw(st.integers(1, 4))
    idx = rng.integers(len(free), size=n_starts + 1)
    return blocked, forb, via, draw(st.booleans()), free[idx[:-1]], free[idx[-1]], draw(st.sampled_from([0, 0, 5]))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(grids())
def test_integer_buckets_equal_float_buckets_on_random_grids(problem):
    blocked, forb, via, cc, starts, goal, max_exp = problem
    srch = Searcher(blocked, corner_cutting=cc, via_cost=via, forbidden_moves=forb)
    fs = srch.flat_index(starts)
    fg = int(srch.flat_index(goal[None])[0])
    for alg in (K.ALG_ERA, K.ALG_RA):
        _same(srch, alg, fs, fg, max_exp)


def test_searcher_uses_float_buckets_for_a_fractional_via_cost():
    g = np.zeros((2, 5, 5), dtype=bool)
    assert Searcher(g, via_cost=1.5)._query_state(K.ALG_ERA)[-1] is K.SEARCH_FLOAT[K.ALG_ERA]
    assert Searcher(g, via_cost=3.0)._query_state(K.ALG_ERA)[-1] is K.SEARCH[K.ALG_ERA]
    assert Searcher(g[:1], via_cost=1.5)._query_state(K.ALG_RA)[-1] is K.SEARCH[K.ALG_RA]  # one layer: no vias


# --- keys past IKEY_LIMIT: RANGE, and find reruns with float buckets ----------------------

def _corridor(wall: int | None = None) -> tuple[Searcher, int]:
    """A searcher on a corridor 2**19 + 4 cells long (blocked at column `wall`), and its width."""
    width = K.IKEY_LIMIT + 4
    g = np.zeros((1, width), dtype=bool)
    if wall is not None:
        g[0, wall] = True
    return Searcher(g), width


def _integer_then_float(srch: Searcher, alg: int, start: int, goal: int) -> tuple:
    """`_run` of the query from column `start` to column `goal` with integer buckets, then
    with float ones (each on fresh buckets)."""
    fs = srch.flat_index(np.array([[0, 0, start]]))
    fg = int(srch.flat_index(np.array([[0, 0, goal]]))[0])
    bi, prv = _buckets(srch, alg)
    aborted = _run(K.SEARCH[alg], srch, bi, prv, fs, fg)
    bf, _ = _buckets(srch, alg)
    return aborted, _run(K.SEARCH_FLOAT[alg], srch, bf, prv, fs, fg)


@pytest.mark.parametrize("start_col", [0, 3])
def test_range_falls_back_to_float_buckets(start_col):
    """A corridor 2**19 + 4 cells long: from column 0 the start's key is already past the limit;
    from column 3 the first push to the left (+2 in P) is."""
    srch, width = _corridor()
    for alg, name in ((K.ALG_ERA, "era"), (K.ALG_RA, "ra")):
        aborted, ref = _integer_then_float(srch, alg, start_col, width - 1)
        assert aborted[0] == K.RANGE
        p = srch.find((0, start_col), (0, width - 1), algorithm=name)
        assert p.found and p.length == width - 1 - start_col
        assert p.expanded == ref[1] + aborted[1]
        np.testing.assert_array_equal(p.cells[:, 1], np.arange(start_col, width))


def test_range_after_expansions_counts_the_aborted_run():
    """A wall 5 cells right of the start: the search first takes the cells before it, then
    goes left, each step 2 more in P, until a key passes IKEY_LIMIT after ~500 expansions.
    `find` reruns with float buckets and counts the aborted run's expansions as well, in
    `expanded` and against `max_expansions`."""
    start = 1000
    srch, width = _corridor(wall=start + 5)
    for alg, name in ((K.ALG_ERA, "era"), (K.ALG_RA, "ra")):
        aborted, ref = _integer_then_float(srch, alg, start, width - 1)
        assert aborted[0] == K.RANGE and 400 < aborted[1] < 600
        assert ref[0] == K.NOT_FOUND and ref[1] == start + 5
        p = srch.find((0, start), (0, width - 1), algorithm=name)
        assert not p.found and p.status == "unreachable"
        assert p.expanded == ref[1] + aborted[1]
        cap = aborted[1] + 100  # the rerun may expand only the 100 left
        lim = srch.find((0, start), (0, width - 1), algorithm=name, max_expansions=cap)
        assert lim.status == "limit" and lim.expanded == cap + 1
        assert srch.find((0, start), (0, width - 1), algorithm=name, max_expansions=aborted[1]).status == "limit"


# --- MovingAI ---------------------------------------------------------------------------------

def _bench_queries():
    """The 642 MovingAI queries of `bench_search.py --breakdown` (its maps and pairs)."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import bench_search as B
    finally:
        sys.path.pop(0)
    args = B.argparse.Namespace(quick=False, sizes=[], half_2000=False, pairs=30, no_movingai=False)
    maps, _note = B.build_maps(args, np.random.default_rng(20240601))
    return [m for m in maps if m["category"] in B.MOVINGAI_CATS]


@pytest.mark.skipif(not MOVINGAI.is_dir(), reason=f"MovingAI benchmarks not found at {MOVINGAI}")
def test_integer_buckets_equal_float_buckets_on_movingai():
    """ERA* on all 642 queries; RA* and ERA* with corner cutting on every fourth."""
    maps = _bench_queries()
    n = 0
    for m in maps:
        for cc in (False, True):
            srch = Searcher(m["blocked"], corner_cutting=cc)
            for i, (s, g, _ref) in enumerate(m["pairs"]):
                fs = np.array([srch._fast_flat(s)], dtype=np.int64)
                fg = srch._fast_flat(g)
                algs = (K.ALG_ERA, K.ALG_RA) if not cc else (K.ALG_ERA,)
                for alg in algs if i % 4 == 0 else algs[:1] if not cc else ():
                    assert _same(srch, alg, fs, fg)[0] == K.FOUND
                    n += alg == K.ALG_ERA and not cc
    assert n == 642


@pytest.mark.nojit
def test_integer_buckets_nojit():
    """The same comparison with the kernels as plain Python (NUMBA_DISABLE_JIT=1)."""
    rng = np.random.default_rng(3)
    g = rng.random((2, 7, 8)) < 0.2
    g[0, 0, 0] = g[1, 6, 7] = g[0, 6, 0] = False
    srch = Searcher(g, via_cost=2.0)
    fs = srch.flat_index(np.array([[0, 0, 0], [0, 6, 0]]))
    fg = int(srch.flat_index(np.array([[1, 6, 7]]))[0])
    for alg in (K.ALG_ERA, K.ALG_RA):
        _same(srch, alg, fs, fg)
