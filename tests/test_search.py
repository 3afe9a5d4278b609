"""find_path / Searcher against an independent Dijkstra, on random grids and MovingAI maps.

Every path a test sees goes through tests/validate.py (`check_result` -> `validate_path`),
which recomputes length / vias / cost from the cells alone.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path as FsPath

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from era_route.errors import SearchError
from era_route.search import Searcher, find_path
from reference import dijkstra, reachable
from validate import ROOT2, check_cost, check_result, validate_path

ALGS = ("era", "ra", "astar")
TOL = 1e-9
FAST = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow])


# --------------------------------------------------------------------------------------
# random problems
# --------------------------------------------------------------------------------------
@dataclass
class Problem:
    blocked: np.ndarray
    starts: list  # list of cells (tuples)
    goal: tuple
    corner_cutting: bool
    forbidden: np.ndarray | None
    via_cost: float

    @property
    def kw(self):
        return dict(corner_cutting=self.corner_cutting, forbidden_moves=self.forbidden, via_cost=self.via_cost)

    @property
    def vkw(self):
        return dict(corner_cutting=self.corner_cutting, forbidden=self.forbidden, via_cost=self.via_cost)

    def start_arg(self):
        return self.starts[0] if len(self.starts) == 1 else self.starts


VIA_COSTS = st.one_of(st.sampled_from([0.0, 0.5, 1.0, 1.0, 2.0, 3.0, 1.25, 7.5]),
                      st.floats(0.0, 10.0, allow_nan=False, allow_infinity=False))


def random_cell(rng, shape):
    return tuple(int(rng.integers(0, n)) for n in shape)


@st.composite
def problems(draw, max_starts=1, three_d=None, forbidden=None):
    is3d = draw(st.booleans()) if three_d is None else three_d
    if is3d:
        shape = (draw(st.integers(2, 3)), draw(st.integers(1, 14)), draw(st.integers(1, 14)))
    else:
        shape = (draw(st.integers(1, 25)), draw(st.integers(1, 25)))
    density = draw(st.sampled_from([0.0, 0.1, 0.2, 0.3, 0.35, 0.4, 0.5, 0.6]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    blocked = rng.random(shape) < density
    n_starts = draw(st.integers(1, max_starts))
    starts = [random_cell(rng, shape) for _ in range(n_starts)]
    goal = random_cell(rng, shape)
    fb = None
    use_forb = draw(st.booleans()) if forbidden is None else forbidden
    if use_forb:
        pf = draw(st.sampled_from([0.05, 0.15, 0.3, 0.6]))
        bits = rng.random(shape + (10,)) < pf
        fb = (bits * (1 << np.arange(10))).sum(axis=-1).astype(np.uint16)
    if is3d and draw(st.booleans()):
        # stress the goal's own row/column on the other layers (planar offset (0, 0) to the
        # goal, the ERA* case outside the paper's 28): make the cells there reachable but
        # the direct via into the goal awkward, so they get expanded
        gl, gr, gc = goal
        column = blocked[:, gr, gc]
        column[:] = False
        if fb is None:
            fb = np.zeros(shape, dtype=np.uint16)
        for l in range(shape[0]):
            if l != gl:
                fb[l, gr, gc] |= (1 << 8) | (1 << 9)
    for c in starts + [goal]:
        blocked[c] = False
    return Problem(blocked, starts, goal, draw(st.booleans()), fb, draw(VIA_COSTS))


def run(p: Problem, alg: str, searcher: Searcher | None = None):
    """One query, validated; returns (Path, PathCheck or None)."""
    if searcher is None:
        res = find_path(p.blocked, p.start_arg(), p.goal, algorithm=alg, **p.kw)
    else:
        res = searcher.find(p.start_arg(), p.goal, algorithm=alg)
    chk = check_result(res, p.blocked, p.starts, p.goal, **p.vkw)
    assert res.algorithm == alg
    return res, chk


# --------------------------------------------------------------------------------------
# properties on random grids
# --------------------------------------------------------------------------------------
@settings(max_examples=1500, **FAST)
@given(problems())
def test_astar_equals_dijkstra(p):
    ref = dijkstra(p.blocked, p.starts, p.goal, **p.vkw)
    res, chk = run(p, "astar")
    assert res.found == (ref is not None)
    if ref is not None:
        assert abs(res.cost - ref) < TOL, (res.cost, ref)
        assert abs(chk.cost - ref) < TOL


@settings(max_examples=1500, **FAST)
@given(problems())
def test_era_and_ra_found_iff_reachable_never_shorter_and_identical(p):
    ref = dijkstra(p.blocked, p.starts, p.goal, **p.vkw)
    assert (ref is not None) == reachable(p.blocked, p.starts, p.goal, corner_cutting=p.corner_cutting,
                                          forbidden=p.forbidden)
    era, echk = run(p, "era")
    ra, rchk = run(p, "ra")
    assert era.found == (ref is not None)
    assert ra.found == (ref is not None)
    if ref is not None:
        assert echk.cost >= ref - TOL, (echk.cost, ref)
        assert rchk.cost >= ref - TOL, (rchk.cost, ref)
    # documented: ERA* and RA* order the queue identically, so they return the same path
    assert np.array_equal(era.cells, ra.cells)
    assert era.cost == ra.cost and era.vias == ra.vias


@settings(max_examples=800, **FAST)
@given(problems(max_starts=4))
def test_several_starts(p):
    per_start = [dijkstra(p.blocked, s, p.goal, **p.vkw) for s in p.starts]
    finite = [c for c in per_start if c is not None]
    best = min(finite) if finite else None
    multi = dijkstra(p.blocked, p.starts, p.goal, **p.vkw)
    assert (best is None) == (multi is None)
    if best is not None:
        assert abs(multi - best) < TOL
    for alg in ALGS:
        res, chk = run(p, alg)  # validates: begins at one of the starts
        assert res.found == (best is not None)
        if best is None:
            continue
        check_cost(alg, res.cost, best, TOL)


@settings(max_examples=300, **FAST)
@given(problems(), st.data())
def test_searcher_reuse_and_determinism(p, data):
    """Many queries on one Searcher == fresh find_path each time; repeats are identical."""
    s = Searcher(p.blocked, **p.kw)
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    free = np.argwhere(~p.blocked)
    queries = [(p.starts, p.goal, "era")]
    for _ in range(8):
        n = int(rng.integers(1, 3))
        starts = [tuple(int(v) for v in free[rng.integers(len(free))]) for _ in range(n)]
        goal = tuple(int(v) for v in free[rng.integers(len(free))])
        queries.append((starts, goal, ALGS[int(rng.integers(3))]))
    first = []
    for starts, goal, alg in queries:
        q = Problem(p.blocked, starts, goal, p.corner_cutting, p.forbidden, p.via_cost)
        reused, _ = run(q, alg, searcher=s)
        fresh, _ = run(q, alg)
        assert np.array_equal(reused.cells, fresh.cells), (starts, goal, alg)
        assert reused.found == fresh.found and reused.status == fresh.status
        assert reused.cost == fresh.cost and reused.expanded == fresh.expanded
        first.append(reused)
    # the same sequence again on the same Searcher, and on a fresh Searcher
    s2 = Searcher(p.blocked, **p.kw)
    for (starts, goal, alg), before in zip(queries, first):
        q = Problem(p.blocked, starts, goal, p.corner_cutting, p.forbidden, p.via_cost)
        again, _ = run(q, alg, searcher=s)
        other, _ = run(q, alg, searcher=s2)
        assert np.array_equal(again.cells, before.cells)
        assert np.array_equal(other.cells, before.cells)


@settings(max_examples=200, **FAST)
@given(problems(), st.data())
def test_searcher_grid_edits_between_queries(p, data):
    """Editing Searcher.blocked between queries behaves like a fresh search on the edited grid."""
    s = Searcher(p.blocked, **p.kw)
    grid = p.blocked.copy()
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    for _ in range(4):
        res0, _ = run(p, "astar", searcher=s) if np.array_equal(grid, p.blocked) else (None, None)
        # block a few random cells (never the endpoints)
        for _ in range(3):
            c = random_cell(rng, grid.shape)
            if c not in p.starts and c != p.goal:
                grid[c] = True
        s.blocked[...] = grid if grid.ndim == 3 else grid[None]
        q = Problem(grid.copy(), p.starts, p.goal, p.corner_cutting, p.forbidden, p.via_cost)
        ref = dijkstra(q.blocked, q.starts, q.goal, **q.vkw)
        for alg in ALGS:
            r, chk = run(q, alg, searcher=s)
            f, _ = run(q, alg)
            assert np.array_equal(r.cells, f.cells)
            assert r.found == (ref is not None)
            if alg == "astar" and ref is not None:
                assert abs(r.cost - ref) < TOL


@settings(max_examples=600, **FAST)
@given(problems(max_starts=3, three_d=True))
def test_era_equals_ra_3d(p):
    """3-D grids, half of them with the goal's row/column on the other layers made awkward
    (vias there forbidden): nodes at planar offset (0, 0) from the goal get expanded, the
    ERA* case that is not among the paper's 28 matrices."""
    era, echk = run(p, "era")
    ra, _ = run(p, "ra")
    assert np.array_equal(era.cells, ra.cells)
    assert era.found == reachable(p.blocked, p.starts, p.goal, corner_cutting=p.corner_cutting,
                                  forbidden=p.forbidden)


def test_era_equals_ra_seeded_sweep():
    """Many small 3-D grids (seeded): ERA* and RA* return the same cells."""
    rng = np.random.default_rng(20240601)
    mismatches = []
    for i in range(3000):
        shape = (int(rng.integers(2, 5)), int(rng.integers(1, 12)), int(rng.integers(1, 16)))
        blocked = rng.random(shape) < rng.choice([0.0, 0.1, 0.2, 0.3, 0.4])
        s, t = random_cell(rng, shape), random_cell(rng, shape)
        blocked[s] = blocked[t] = False
        fb = None
        if rng.random() < 0.5:
            fb = ((rng.random(shape + (10,)) < 0.2) * (1 << np.arange(10))).sum(-1).astype(np.uint16)
        kw = dict(corner_cutting=bool(rng.random() < 0.5), via_cost=float(rng.choice([0.0, 0.5, 1.0, 2.0, 4.5])))
        era = find_path(blocked, s, t, algorithm="era", forbidden_moves=fb, **kw)
        ra = find_path(blocked, s, t, algorithm="ra", forbidden_moves=fb, **kw)
        check_result(era, blocked, s, t, forbidden=fb, **kw)
        check_result(ra, blocked, s, t, forbidden=fb, **kw)
        if not np.array_equal(era.cells, ra.cells):
            mismatches.append((i, shape, s, t))
    assert not mismatches, mismatches[:5]


def _grid(layers):
    return np.array([[[ch == "#" for ch in row] for row in layer] for layer in layers])


# minimal ERA*/RA* mismatches found while the kernels gave the nodes at planar offset (0, 0)
# from the goal (right above / below it) one of the 28 matrices instead of 2 * dist
REGRESSIONS = [
    dict(blocked=_grid([["..", "#.", ".."], ["..", "..", ".."], ["..", "..", ".."]]),
         start=(0, 0, 1), goal=(2, 2, 1), via_cost=1.0,
         forbidden={(0, 2, 1): 928, (1, 1, 1): 100}),
    dict(blocked=_grid([["............", ".........#.."], ["............", "..........##"],
                        ["............", "..........#."], ["............", "............"]]),
         start=(1, 1, 0), goal=(0, 1, 11), via_cost=0.0, forbidden={}),
]


@pytest.mark.parametrize("case", REGRESSIONS, ids=["forbidden-3x3x2", "blocked-4x2x12"])
def test_era_equals_ra_regressions(case):
    g = case["blocked"]
    fb = None
    if case["forbidden"]:
        fb = np.zeros(g.shape, dtype=np.uint16)
        for c, m in case["forbidden"].items():
            fb[c] = m
    kw = dict(via_cost=case["via_cost"])
    ref = dijkstra(g, case["start"], case["goal"], forbidden=fb, **kw)
    out = {}
    for alg in ALGS:
        out[alg] = find_path(g, case["start"], case["goal"], algorithm=alg, forbidden_moves=fb, **kw)
        check_result(out[alg], g, case["start"], case["goal"], forbidden=fb, **kw)
    assert abs(out["astar"].cost - ref) < TOL
    assert np.array_equal(out["era"].cells, out["ra"].cells), (out["era"].cells.tolist(), out["ra"].cells.tolist())
    assert out["era"].cost == out["ra"].cost


def test_generation_counter_wraparound():
    """Queries across the stamp reset (generation near kernels.GEN_LIMIT) still give fresh
    results. White-box: it sets the Searcher's private generation counter."""
    rng = np.random.default_rng(7)
    blocked = rng.random((12, 12)) < 0.3
    blocked[0, 0] = blocked[11, 11] = blocked[0, 11] = False
    s = Searcher(blocked)
    expect = {alg: find_path(blocked, (0, 0), (11, 11), algorithm=alg) for alg in ALGS}
    import era_route.kernels as K
    s._gen = K.GEN_LIMIT - 4  # the next queries cross the reset
    for i in range(8):
        for alg in ALGS:
            goal = (11, 11) if i % 2 == 0 else (0, 11)
            r = s.find((0, 0), goal, algorithm=alg)
            check_result(r, blocked, (0, 0), goal)
            if goal == (11, 11):
                assert np.array_equal(r.cells, expect[alg].cells)
            else:
                f = find_path(blocked, (0, 0), goal, algorithm=alg)
                check_result(f, blocked, (0, 0), goal)
                assert np.array_equal(r.cells, f.cells)


@settings(max_examples=400, **FAST)
@given(problems(three_d=True))
def test_three_d_astar_and_era(p):
    ref = dijkstra(p.blocked, p.starts, p.goal, **p.vkw)
    for alg in ALGS:
        res, chk = run(p, alg)
        assert res.found == (ref is not None)
        if ref is not None:
            check_cost(alg, res.cost, ref, TOL)


# --------------------------------------------------------------------------------------
# edge cases
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("alg", ALGS)
def test_start_equals_goal(alg):
    g = np.zeros((5, 6), dtype=bool)
    r = find_path(g, (2, 3), (2, 3), algorithm=alg)
    chk = check_result(r, g, (2, 3), (2, 3))
    assert r.found and len(r.cells) == 1 and r.length == 0 and r.cost == 0 and chk.length == 0
    # several starts, one of them the goal
    r = find_path(g, [(0, 0), (2, 3)], (2, 3), algorithm=alg)
    check_result(r, g, [(0, 0), (2, 3)], (2, 3))
    assert len(r.cells) == 1 and r.cost == 0
    # 3-D
    g3 = np.zeros((2, 3, 3), dtype=bool)
    r = find_path(g3, (1, 2, 0), (1, 2, 0), algorithm=alg)
    check_result(r, g3, (1, 2, 0), (1, 2, 0))
    assert len(r.cells) == 1 and r.cost == 0


@pytest.mark.parametrize("alg", ALGS)
def test_one_by_one(alg):
    g = np.zeros((1, 1), dtype=bool)
    r = find_path(g, (0, 0), (0, 0), algorithm=alg)
    check_result(r, g, (0, 0), (0, 0))
    assert r.found and r.cells.tolist() == [[0, 0]]
    g3 = np.zeros((3, 1, 1), dtype=bool)
    r = find_path(g3, (0, 0, 0), (2, 0, 0), algorithm=alg, via_cost=2.5)
    chk = check_result(r, g3, (0, 0, 0), (2, 0, 0), via_cost=2.5)
    assert r.cells.tolist() == [[0, 0, 0], [1, 0, 0], [2, 0, 0]]
    assert chk.vias == 2 and chk.length == 0 and abs(r.cost - 5.0) < TOL


@pytest.mark.parametrize("alg", ALGS)
@pytest.mark.parametrize("n", [2, 7, 40])
def test_one_row_and_one_column(alg, n):
    for g, s, t in ((np.zeros((1, n), bool), (0, 0), (0, n - 1)), (np.zeros((n, 1), bool), (0, 0), (n - 1, 0))):
        r = find_path(g, s, t, algorithm=alg)
        chk = check_result(r, g, s, t)
        assert r.found and len(r.cells) == n and abs(chk.length - (n - 1)) < TOL
        r = find_path(g, t, s, algorithm=alg)
        check_result(r, g, t, s)
        assert len(r.cells) == n
        if n > 2:  # a block in the middle cuts the line
            g2 = g.copy()
            g2.reshape(-1)[n // 2] = True
            r = find_path(g2, s, t, algorithm=alg)
            check_result(r, g2, s, t)
            assert not r.found and r.status == "unreachable" and len(r.cells) == 0


@pytest.mark.parametrize("alg", ALGS)
def test_unreachable_goal(alg):
    g = np.zeros((9, 9), dtype=bool)
    g[3:6, 3:6] = True
    g[4, 4] = False  # enclosed
    r = find_path(g, (0, 0), (4, 4), algorithm=alg)
    check_result(r, g, (0, 0), (4, 4))
    assert not r.found and r.status == "unreachable" and r.cells.shape == (0, 2)
    # with corner cutting the ring still has no diagonal gap
    r = find_path(g, (0, 0), (4, 4), algorithm=alg, corner_cutting=True)
    assert not r.found
    # enclosed on another layer, no via possible
    g3 = np.zeros((2, 5, 5), dtype=bool)
    g3[1] = True
    g3[1, 2, 2] = False
    g3[0, 2, 2] = True
    r = find_path(g3, (0, 0, 0), (1, 2, 2), algorithm=alg)
    check_result(r, g3, (0, 0, 0), (1, 2, 2))
    assert not r.found and r.cells.shape == (0, 3)


def test_all_blocked_raises():
    g = np.ones((4, 4), dtype=bool)
    with pytest.raises(ValueError, match="start"):
        find_path(g, (0, 0), (3, 3))
    g[0, 0] = False
    with pytest.raises(ValueError, match="goal"):
        find_path(g, (0, 0), (3, 3))
    g = np.ones((4, 4), dtype=bool)
    g[3, 3] = False
    with pytest.raises(ValueError, match="start"):
        find_path(g, (0, 0), (3, 3))


def via_bridge_grid():
    """2 layers, 5 x 7. Layer 0 has a wall at column 3; layer 1 is solid except row 2,
    columns 2..4: the only way across is up at (2,2), along, down at (2,4)."""
    g = np.zeros((2, 5, 7), dtype=bool)
    g[0, :, 3] = True
    g[1] = True
    g[1, 2, 2:5] = False
    return g


@pytest.mark.parametrize("alg", ALGS)
@pytest.mark.parametrize("via_cost", [0.0, 0.5, 1.0, 2.75, 10.0])
def test_only_a_via_path_exists(alg, via_cost):
    g = via_bridge_grid()
    s, t = (0, 2, 0), (0, 2, 6)
    r = find_path(g, s, t, algorithm=alg, via_cost=via_cost)
    chk = check_result(r, g, s, t, via_cost=via_cost)
    assert r.found and chk.vias == 2 and r.vias == 2
    assert abs(r.cost - (r.length + 2 * via_cost)) < TOL
    ref = dijkstra(g, s, t, via_cost=via_cost)
    assert abs(ref - (6 + 2 * via_cost)) < TOL
    if alg == "astar":
        assert abs(r.cost - ref) < TOL and abs(r.length - 6) < TOL
    layers = r.cells[:, 0].tolist()
    assert layers[0] == 0 and layers[-1] == 0 and 1 in layers
    # with the bridge gone there is no path
    g2 = g.copy()
    g2[1, 2, 3] = True
    r = find_path(g2, s, t, algorithm=alg, via_cost=via_cost)
    assert not r.found


@pytest.mark.parametrize("alg", ALGS)
def test_three_layers_forced_vias(alg):
    """Start on layer 0, goal on layer 2, each layer walled so the path must use all three."""
    g = np.zeros((3, 6, 9), dtype=bool)
    g[0, :, 2] = True  # layer 0: only columns 0..1 reachable from the start
    g[1, :, 5] = True  # layer 1: columns 0..4 usable
    g[2, :, :3] = True  # layer 2: columns 3..8 usable
    g[1, :, 0] = True
    s, t = (0, 0, 0), (2, 5, 8)
    for via_cost in (0.0, 1.0, 3.5):
        ref = dijkstra(g, s, t, via_cost=via_cost)
        r = find_path(g, s, t, algorithm=alg, via_cost=via_cost)
        chk = check_result(r, g, s, t, via_cost=via_cost)
        assert r.found and chk.vias == 2
        assert abs(r.cost - (chk.length + 2 * via_cost)) < TOL
        assert sorted(set(r.cells[:, 0].tolist())) == [0, 1, 2]
        check_cost(alg, r.cost, ref, TOL)


@pytest.mark.parametrize("alg", ALGS)
def test_corner_cutting_squeeze(alg):
    g = np.array([[False, True], [True, False]])
    r = find_path(g, (0, 0), (1, 1), algorithm=alg, corner_cutting=True)
    chk = check_result(r, g, (0, 0), (1, 1), corner_cutting=True)
    assert r.found and len(r.cells) == 2 and abs(chk.length - ROOT2) < TOL
    with pytest.raises(AssertionError):  # the validator itself rejects it without corner cutting
        validate_path(g, r.cells, (0, 0), (1, 1), corner_cutting=False)
    r = find_path(g, (0, 0), (1, 1), algorithm=alg, corner_cutting=False)
    check_result(r, g, (0, 0), (1, 1))
    assert not r.found
    # one corner blocked: the diagonal needs corner cutting, otherwise go around
    g = np.zeros((2, 2), dtype=bool)
    g[0, 1] = True
    r = find_path(g, (0, 0), (1, 1), algorithm=alg, corner_cutting=False)
    chk = check_result(r, g, (0, 0), (1, 1))
    assert abs(chk.length - 2) < TOL and len(r.cells) == 3
    r = find_path(g, (0, 0), (1, 1), algorithm=alg, corner_cutting=True)
    chk = check_result(r, g, (0, 0), (1, 1), corner_cutting=True)
    assert abs(chk.length - ROOT2) < TOL


# move k -> (dr, dc), restated (grid.py numbering)
MOVES = [(0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1)]


@pytest.mark.parametrize("alg", ALGS)
@pytest.mark.parametrize("k", range(8))
def test_forbidden_move_blocks_exactly_that_move(alg, k):
    g = np.zeros((3, 3), dtype=bool)
    c = (1, 1)
    dr, dc = MOVES[k]
    t = (1 + dr, 1 + dc)
    step = ROOT2 if k % 2 else 1.0
    # nothing forbidden: the single step
    r = find_path(g, c, t, algorithm=alg)
    assert len(r.cells) == 2
    # forbid move k at the centre: the path must detour
    fb = np.zeros((3, 3), dtype=np.uint16)
    fb[c] = 1 << k
    r = find_path(g, c, t, algorithm=alg, forbidden_moves=fb)
    chk = check_result(r, g, c, t, forbidden=fb)
    assert r.found and len(r.cells) > 2 and chk.length > step + TOL
    if alg == "astar":
        assert abs(r.cost - dijkstra(g, c, t, forbidden=fb)) < TOL
    # forbid every move except k: only the direct step remains
    fb[c] = ((1 << 10) - 1) & ~(1 << k)
    r = find_path(g, c, t, algorithm=alg, forbidden_moves=fb)
    chk = check_result(r, g, c, t, forbidden=fb)
    assert r.cells.tolist() == [list(c), list(t)] and abs(chk.length - step) < TOL
    # forbidding k only at a different cell changes nothing
    fb[...] = 0
    fb[t] = 1 << k
    r = find_path(g, c, t, algorithm=alg, forbidden_moves=fb)
    assert len(r.cells) == 2
    # the reverse move is not forbidden by bit k: t -> c is still one step (k + 4 is its number)
    fb[...] = 0
    fb[c] = 1 << k
    r = find_path(g, t, c, algorithm=alg, forbidden_moves=fb)
    check_result(r, g, t, c, forbidden=fb)
    assert len(r.cells) == 2


@pytest.mark.parametrize("alg", ALGS)
def test_forbidden_via_bits(alg):
    g = np.zeros((2, 1, 1), dtype=bool)
    fb = np.zeros((2, 1, 1), dtype=np.uint16)
    fb[0, 0, 0] = 1 << 8  # no going up from layer 0
    r = find_path(g, (0, 0, 0), (1, 0, 0), algorithm=alg, forbidden_moves=fb)
    assert not r.found
    r = find_path(g, (1, 0, 0), (0, 0, 0), algorithm=alg, forbidden_moves=fb)
    check_result(r, g, (1, 0, 0), (0, 0, 0), forbidden=fb)
    assert r.found and r.vias == 1
    fb[...] = 0
    fb[1, 0, 0] = 1 << 9  # no going down from layer 1
    r = find_path(g, (1, 0, 0), (0, 0, 0), algorithm=alg, forbidden_moves=fb)
    assert not r.found
    fb[0, 0, 0] = 1 << 9  # down from layer 0 does not exist anyway; up is allowed
    r = find_path(g, (0, 0, 0), (1, 0, 0), algorithm=alg, forbidden_moves=fb)
    check_result(r, g, (0, 0, 0), (1, 0, 0), forbidden=fb)
    assert r.found


@pytest.mark.parametrize("alg", ALGS)
def test_max_expansions_limit(alg):
    g = np.zeros((30, 30), dtype=bool)
    g[5:25, 15] = True
    r = find_path(g, (0, 0), (29, 29), algorithm=alg, max_expansions=3)
    check_result(r, g, (0, 0), (29, 29))
    assert not r.found and r.status == "limit" and len(r.cells) == 0
    r = find_path(g, (0, 0), (29, 29), algorithm=alg, max_expansions=0)
    check_result(r, g, (0, 0), (29, 29))
    assert r.found and r.status == "found"
    r2 = find_path(g, (0, 0), (29, 29), algorithm=alg, max_expansions=10**6)
    check_result(r2, g, (0, 0), (29, 29))
    assert np.array_equal(r.cells, r2.cells)
    with pytest.raises(ValueError, match="max_expansions"):
        find_path(g, (0, 0), (29, 29), algorithm=alg, max_expansions=-1)


def test_validator_rejects_bad_paths():
    """The validator every test relies on must itself catch bad paths."""
    g = np.zeros((3, 4), dtype=bool)
    g[1, 1] = True
    ok = [(0, 0), (0, 1), (0, 2), (1, 2), (2, 3)]
    chk = validate_path(g, ok, (0, 0), (2, 3))
    assert abs(chk.length - (3 + ROOT2)) < TOL and chk.vias == 0
    bad = [
        dict(cells=[(0, 1), (0, 2)], starts=(0, 0), goal=(0, 2)),  # wrong start
        dict(cells=[(0, 0), (0, 1)], starts=(0, 0), goal=(0, 2)),  # wrong goal
        dict(cells=[(0, 0), (0, 2)], starts=(0, 0), goal=(0, 2)),  # jump
        dict(cells=[(0, 0), (1, 1), (2, 2)], starts=(0, 0), goal=(2, 2)),  # blocked cell
        dict(cells=[(0, 0), (1, 0), (2, 1)], starts=(0, 0), goal=(2, 1)),  # corner cut at (1, 1)
        dict(cells=[(0, 0), (0, 1), (0, 0), (0, 1)], starts=(0, 0), goal=(0, 1)),  # revisit
        dict(cells=[(0, 0), (0, -1)], starts=(0, 0), goal=(0, -1)),  # outside
        dict(cells=[], starts=(0, 0), goal=(0, 0)),  # empty
    ]
    for b in bad:
        cells = np.array(b["cells"], dtype=np.int64).reshape(-1, 2)
        with pytest.raises(AssertionError):
            validate_path(g, cells, b["starts"], b["goal"])
    # corner cut is fine when allowed
    validate_path(g, [(0, 0), (1, 0), (2, 1)], (0, 0), (2, 1), corner_cutting=True)
    # forbidden move 0 (dc = +1) out of (0, 0)
    fb = np.zeros((3, 4), dtype=np.uint16)
    fb[0, 0] = 1
    with pytest.raises(AssertionError):
        validate_path(g, [(0, 0), (0, 1)], (0, 0), (0, 1), forbidden=fb)
    validate_path(g, [(0, 1), (0, 0)], (0, 1), (0, 0), forbidden=fb)
    # vias: same row/col, adjacent layer; bit 8 = up, 9 = down
    g3 = np.zeros((3, 2, 2), dtype=bool)
    chk = validate_path(g3, [(0, 0, 0), (1, 0, 0), (1, 0, 1)], (0, 0, 0), (1, 0, 1), via_cost=2.5)
    assert chk.vias == 1 and abs(chk.cost - 3.5) < TOL
    for cells in ([(0, 0, 0), (2, 0, 0)], [(0, 0, 0), (1, 0, 1)]):
        with pytest.raises(AssertionError):
            validate_path(g3, cells, (0, 0, 0), cells[-1])
    fb3 = np.zeros((3, 2, 2), dtype=np.uint16)
    fb3[0, 0, 0] = 1 << 8
    fb3[1, 0, 0] = 1 << 9
    with pytest.raises(AssertionError):
        validate_path(g3, [(0, 0, 0), (1, 0, 0)], (0, 0, 0), (1, 0, 0), forbidden=fb3)
    with pytest.raises(AssertionError):
        validate_path(g3, [(1, 0, 0), (0, 0, 0)], (1, 0, 0), (0, 0, 0), forbidden=fb3)
    validate_path(g3, [(1, 0, 0), (2, 0, 0)], (1, 0, 0), (2, 0, 0), forbidden=fb3)


def test_reference_dijkstra_small_cases():
    """Hand-checked answers for the reference search itself."""
    g = np.zeros((3, 3), dtype=bool)
    assert abs(dijkstra(g, (0, 0), (2, 2)) - 2 * ROOT2) < TOL
    g[1, 1] = True
    assert abs(dijkstra(g, (0, 0), (2, 2)) - 4) < TOL
    assert abs(dijkstra(g, (0, 0), (2, 2), corner_cutting=True) - (2 + ROOT2)) < TOL
    assert dijkstra(np.array([[False, True], [True, False]]), (0, 0), (1, 1)) is None
    g3 = via_bridge_grid()
    assert abs(dijkstra(g3, (0, 2, 0), (0, 2, 6), via_cost=1.5) - 9) < TOL
    assert dijkstra(np.zeros((2, 2), bool), [(0, 0), (1, 1)], (1, 0)) == 1.0


# --------------------------------------------------------------------------------------
# argument errors
# --------------------------------------------------------------------------------------
G = np.zeros((4, 5), dtype=bool)
G[2, 2] = True
ERRORS = [
    ("start", lambda: find_path(G, (4, 0), (0, 0))),
    ("start", lambda: find_path(G, (-1, 0), (0, 0))),
    ("start", lambda: find_path(G, (0, 5), (0, 0))),
    ("goal", lambda: find_path(G, (0, 0), (0, 5))),
    ("goal", lambda: find_path(G, (0, 0), (-1, -1))),
    ("start", lambda: find_path(G, (2, 2), (0, 0))),
    ("goal", lambda: find_path(G, (0, 0), (2, 2))),
    ("start", lambda: find_path(G, [(0, 0), (2, 2)], (0, 1))),
    ("start", lambda: find_path(G, (0, 0, 0), (0, 1))),
    ("start", lambda: find_path(G, (0.0, 1.0), (0, 1))),
    ("blocked", lambda: find_path(G.astype(float), (0, 0), (0, 1))),
    ("blocked", lambda: find_path(G.astype(int), (0, 0), (0, 1))),
    ("blocked", lambda: find_path(np.zeros(5, dtype=bool), (0,), (1,))),
    ("blocked", lambda: find_path(np.zeros((2, 2, 2, 2), dtype=bool), (0, 0, 0, 0), (0, 0, 0, 1))),
    ("blocked", lambda: find_path(np.zeros((0, 3), dtype=bool), (0, 0), (0, 1))),
    ("algorithm", lambda: find_path(G, (0, 0), (0, 1), algorithm="dijkstra")),
    ("algorithm", lambda: Searcher(G).find((0, 0), (0, 1), algorithm="ERA")),
    ("forbidden_moves", lambda: find_path(G, (0, 0), (0, 1), forbidden_moves=np.zeros((5, 4), np.uint16))),
    ("forbidden_moves", lambda: find_path(G, (0, 0), (0, 1), forbidden_moves=np.zeros((1, 4, 5), np.uint16))),
    ("forbidden_moves", lambda: find_path(G, (0, 0), (0, 1), forbidden_moves=np.zeros((4, 5), np.float64))),
    ("via_cost", lambda: find_path(G, (0, 0), (0, 1), via_cost=-1.0)),
    ("via_cost", lambda: find_path(G, (0, 0), (0, 1), via_cost=-1e-9)),
    ("via_cost", lambda: find_path(G, (0, 0), (0, 1), via_cost=float("nan"))),
    ("via_cost", lambda: find_path(G, (0, 0), (0, 1), via_cost=float("inf"))),
    ("goal", lambda: find_path(np.zeros((2, 3, 3), bool), (0, 0, 0), (2, 0, 0))),
]


@pytest.mark.parametrize("name,call", ERRORS, ids=[f"{i}-{n}" for i, (n, _) in enumerate(ERRORS)])
def test_argument_errors(name, call):
    with pytest.raises(ValueError, match=re.escape(name)) as info:
        call()
    assert isinstance(info.value, SearchError)


def test_caller_arrays_not_modified():
    rng = np.random.default_rng(3)
    g = rng.random((10, 10)) < 0.3
    g[0, 0] = g[9, 9] = False
    fb = (rng.random((10, 10)) < 0.2).astype(np.uint16)
    g0, fb0 = g.copy(), fb.copy()
    for alg in ALGS:
        r = find_path(g, (0, 0), (9, 9), algorithm=alg, forbidden_moves=fb)
        check_result(r, g, (0, 0), (9, 9), forbidden=fb)
    assert np.array_equal(g, g0) and np.array_equal(fb, fb0)


# --------------------------------------------------------------------------------------
# MovingAI benchmarks
# --------------------------------------------------------------------------------------
MOVINGAI = FsPath(__file__).resolve().parents[1].parent / "shared" / "benchmarks" / "movingai"
SAMPLES_PER_MAP = 10


def _map_names():
    if not (MOVINGAI / "maps").is_dir() or not (MOVINGAI / "scen").is_dir():
        return ["<movingai missing>"]
    return sorted(p.name[: -len(".map.scen")] for p in (MOVINGAI / "scen").glob("*.map.scen")
                  if (MOVINGAI / "maps" / p.name[: -len(".scen")]).is_file())


@lru_cache(maxsize=2)
def load_map(path: FsPath) -> np.ndarray:
    """blocked[row=y, col=x]; `. G S` are free, anything else blocked; CRLF tolerated."""
    lines = path.read_bytes().replace(b"\r", b"").split(b"\n")
    header = {}
    i = 0
    while lines[i].strip() != b"map":
        key, _, val = lines[i].strip().partition(b" ")
        header[key] = val
        i += 1
    h, w = int(header[b"height"]), int(header[b"width"])
    rows = lines[i + 1: i + 1 + h]
    assert len(rows) == h and all(len(r) == w for r in rows), path
    chars = np.frombuffer(b"".join(rows), dtype=np.uint8).reshape(h, w)
    free = np.isin(chars, np.frombuffer(b".GS", dtype=np.uint8))
    return ~free


def load_scenarios(path: FsPath):
    out = []
    for line in path.read_text().replace("\r", "").split("\n")[1:]:
        if not line.strip():
            continue
        f = line.split("\t") if "\t" in line else line.split()
        bucket, _map, w, h, sx, sy, gx, gy = (int(v) if j != 1 else v for j, v in enumerate(f[:8]))
        out.append((bucket, int(w), int(h), (int(sy), int(sx)), (int(gy), int(gx)), float(f[8]), f[8]))
    return out


def sample_scenarios(scens, n=SAMPLES_PER_MAP):
    """n scenarios spread evenly over the buckets (the first of each chosen bucket)."""
    by_bucket = {}
    for s in scens:
        by_bucket.setdefault(s[0], s)
    buckets = sorted(by_bucket)
    idx = sorted(set(np.linspace(0, len(buckets) - 1, min(n, len(buckets))).round().astype(int).tolist()))
    return [by_bucket[buckets[i]] for i in idx]


def optimal_tolerance(text: str) -> float:
    decimals = len(text.split(".")[1]) if "." in text else 0
    return 1e-5 if decimals >= 8 else 0.51 * 10.0 ** -decimals + 1e-5


@pytest.mark.parametrize("name", _map_names())
def test_movingai(name):
    if name == "<movingai missing>":
        pytest.skip(f"MovingAI benchmarks not found at {MOVINGAI}")
    blocked = load_map(MOVINGAI / "maps" / f"{name}.map")
    scens = load_scenarios(MOVINGAI / "scen" / f"{name}.map.scen")
    assert scens
    searcher = Searcher(blocked, corner_cutting=False)
    for bucket, w, h, s, t, optimal, text in sample_scenarios(scens):
        assert (h, w) == blocked.shape
        tol = optimal_tolerance(text)
        a = searcher.find(s, t, algorithm="astar")
        achk = check_result(a, blocked, s, t)
        assert a.found, (name, s, t)
        assert abs(achk.length - optimal) < tol, (name, bucket, s, t, achk.length, optimal)
        e = searcher.find(s, t, algorithm="era")
        echk = check_result(e, blocked, s, t)
        assert e.found, (name, s, t)
        assert echk.length >= achk.length - TOL, (name, s, t, echk.length, achk.length)
        assert echk.length >= optimal - tol
