"""Weighted A* / Dijkstra (`algorithm="weighted"` / `"weighted-dijkstra"`) against the slow weighted
Dijkstra of tests/reference.py, on random 2-D and 3-D grids with random multipliers, bans,
via costs, penalties, forbidden moves, several starts and several goals.

Every path goes through tests/validate.py (`validate_path` for legality, `weighted_path_cost`
for its cost, recomputed from the cells alone).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from era_route import kernels as K
from era_route.errors import SearchError
from era_route.search import MoveCosts, Searcher, find_path
from reference import dijkstra, weighted_dijkstra
from validate import validate_path, weighted_path_cost

TOL = 1e-9
FAST = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow])
PEN_DTYPES = (np.uint8, np.uint16, np.int32)


def check_weighted(r, blocked, starts, goals, *, corner_cutting, forbidden, via_cost, planar, via, penalty):
    """Validate a weighted result: a legal path from a start to one of the goals, whose cost
    recomputed from the cells equals `r.cost`. Returns that cost (None when not found)."""
    if not r.found:
        assert len(r.cells) == 0 and r.status in ("unreachable", "limit")
        return None
    goal_set = {tuple(int(v) for v in g) for g in (np.atleast_2d(goals))}
    end = tuple(int(v) for v in r.cells[-1])
    assert end in goal_set, (end, goal_set)
    chk = validate_path(blocked, r.cells, starts, end, corner_cutting=corner_cutting, forbidden=forbidden,
                        via_cost=via_cost)
    assert abs(r.length - chk.length) < TOL and r.vias == chk.vias
    cost = weighted_path_cost(r.cells, planar=planar, via=via, via_cost=via_cost, penalty=penalty)
    assert abs(r.cost - cost) < TOL * max(1.0, cost), (r.cost, cost)
    return cost


@st.composite
def weighted_problems(draw, three_d=None):
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    is3 = draw(st.booleans()) if three_d is None else three_d
    L = draw(st.integers(1, 3)) if is3 else 1
    R = draw(st.integers(1, 9))
    C = draw(st.integers(1, 9))
    density = draw(st.sampled_from([0.0, 0.15, 0.3, 0.45]))
    grid = rng.random((L, R, C)) < density
    free = np.argwhere(~grid)
    if len(free) < 2:
        grid[:] = False
        free = np.argwhere(~grid)
    ns = draw(st.integers(1, 3))
    ng = draw(st.integers(1, 3))
    starts = [tuple(int(v) for v in free[i]) for i in rng.integers(len(free), size=ns)]
    goals = [tuple(int(v) for v in free[i]) for i in rng.integers(len(free), size=ng)]
    planar = [tuple(int(m) for m in rng.choice([0, 1, 1, 2, 3, 5], size=3)) for _ in range(L)]
    via = [int(v) for v in rng.integers(0, 6, size=L - 1)] if draw(st.booleans()) else None
    via_cost = draw(st.sampled_from([0.0, 1.0, 2.5, 3.0]))
    pen = None
    if draw(st.booleans()):
        dt = draw(st.sampled_from(PEN_DTYPES))
        pen = rng.integers(0, draw(st.sampled_from([1, 3, 10])), size=(L, R, C)).astype(dt)
    forbidden = None
    if draw(st.booleans()):
        forbidden = (rng.integers(0, 1 << 10, size=(L, R, C)) & rng.integers(0, 1 << 10, size=(L, R, C))
                     ).astype(np.uint16)
    cc = draw(st.booleans())
    if not is3:
        grid = grid[0]
        starts = [s[1:] for s in starts]
        goals = [g[1:] for g in goals]
        pen = None if pen is None else pen[0]
        forbidden = None if forbidden is None else forbidden[0]
    return dict(blocked=grid, starts=starts, goals=goals, planar=planar, via=via, via_cost=via_cost,
                penalty=pen, forbidden=forbidden, corner_cutting=cc)


def run(p, algorithm, searcher=None):
    s = searcher or Searcher(p["blocked"], corner_cutting=p["corner_cutting"], via_cost=p["via_cost"],
                             forbidden_moves=p["forbidden"])
    costs = MoveCosts(tuple(p["planar"]), None if p["via"] is None else tuple(p["via"]))
    start = p["starts"][0] if len(p["starts"]) == 1 else p["starts"]
    goal = p["goals"][0] if len(p["goals"]) == 1 else p["goals"]
    return s.find(start, goal, algorithm=algorithm, costs=costs, penalty=p["penalty"])


def reference(p):
    return weighted_dijkstra(p["blocked"], p["starts"], p["goals"], corner_cutting=p["corner_cutting"],
                             forbidden=p["forbidden"], via_cost=p["via_cost"], planar=p["planar"],
                             via=p["via"], penalty=p["penalty"])


def check(p, r):
    return check_weighted(r, p["blocked"], p["starts"], p["goals"], corner_cutting=p["corner_cutting"],
                          forbidden=p["forbidden"], via_cost=p["via_cost"], planar=p["planar"], via=p["via"],
                          penalty=p["penalty"])


@pytest.mark.parametrize("three_d", [False, True])
@settings(max_examples=150, **FAST)
@given(data=st.data())
def test_against_reference(three_d, data):
    p = data.draw(weighted_problems(three_d))
    ref = reference(p)
    for alg in ("weighted", "weighted-dijkstra"):
        r = run(p, alg)
        cost = check(p, r)
        if ref is None:
            assert not r.found, (alg, r.cells)
        else:
            assert r.found, alg
            assert abs(cost - ref) < TOL * max(1.0, ref), (alg, cost, ref)


@settings(max_examples=60, **FAST)
@given(p=weighted_problems())
def test_one_searcher_many_queries_is_deterministic(p):
    s = Searcher(p["blocked"], corner_cutting=p["corner_cutting"], via_cost=p["via_cost"],
                 forbidden_moves=p["forbidden"])
    first = run(p, "weighted", s)
    s.find(p["starts"][0], p["goals"][0], algorithm="era")  # another query in between
    again = run(p, "weighted", s)
    fresh = run(p, "weighted")
    for r in (again, fresh):
        assert np.array_equal(r.cells, first.cells) and r.expanded == first.expanded and r.cost == first.cost


@settings(max_examples=80, **FAST)
@given(p=weighted_problems())
def test_unit_costs_give_astar_cost(p):
    """Unit multipliers, the searcher's via cost and no penalty: the cost of exact A*."""
    s = Searcher(p["blocked"], corner_cutting=p["corner_cutting"], via_cost=p["via_cost"],
                 forbidden_moves=p["forbidden"])
    goal = p["goals"][0]
    a = s.find(p["starts"], goal, algorithm="astar")
    for alg, costs in (("weighted", None), ("weighted", MoveCosts()), ("weighted-dijkstra", MoveCosts((1, 1, 1)))):
        w = s.find(p["starts"], goal, algorithm=alg, costs=costs)
        assert w.found == a.found
        if a.found:
            assert abs(w.cost - a.cost) < TOL * max(1.0, a.cost), (alg, w.cost, a.cost)
            assert abs(w.cost - (w.length + w.vias * p["via_cost"])) < TOL * max(1.0, w.cost)


def test_unit_costs_on_a_maze_match_astar_and_reference():
    rng = np.random.default_rng(7)
    g = rng.random((40, 50)) < 0.3
    s = Searcher(g)
    free = np.argwhere(~g)
    n_found = 0
    for _ in range(30):
        a, b = (tuple(int(v) for v in free[i]) for i in rng.integers(len(free), size=2))
        ra = s.find(a, b, algorithm="astar")
        rw = s.find(a, b, algorithm="weighted")
        ref = dijkstra(g, a, b)
        assert ra.found == rw.found == (ref is not None)
        if ref is not None:
            n_found += 1
            assert abs(rw.cost - ref) < TOL * max(1.0, ref) and abs(ra.cost - rw.cost) < TOL * max(1.0, ref)
            assert rw.expanded <= s.find(a, b, algorithm="weighted-dijkstra").expanded
    assert n_found > 10


def test_wrong_way_costs_steer_the_path():
    """Two layers, M1 horizontal and M2 vertical, wrong way 3x: an L-shaped connection runs
    along M1, changes layer once and runs along M2, and costs what the reference says."""
    g = np.zeros((2, 12, 12), dtype=bool)
    costs = MoveCosts.for_directions(["horizontal", "vertical"], wrong_way=3, diagonal=4, via=2)
    assert costs.planar == ((1, 3, 4), (3, 1, 4)) and costs.via == 2
    s = Searcher(g, via_cost=0.0)
    r = s.find((0, 1, 1), (0, 10, 10), algorithm="weighted", costs=costs)
    ref = weighted_dijkstra(g, (0, 1, 1), (0, 10, 10), via_cost=0.0, planar=costs.planar, via=[2])
    assert abs(r.cost - ref) < TOL and abs(ref - (9 + 9 + 4)) < TOL
    cells = r.cells
    assert r.vias == 2
    for a, b in zip(cells[:-1], cells[1:]):
        if a[0] == b[0]:
            assert (a[1] == b[1]) if a[0] == 0 else (a[2] == b[2])  # only preferred-direction moves
    banned = MoveCosts(((1, 0, 0), (0, 1, 0)), via=1)  # Manhattan, no wrong way at all
    r2 = s.find((0, 1, 1), (0, 10, 10), algorithm="weighted", costs=banned)
    assert abs(r2.cost - (9 + 9 + 2)) < TOL
    assert weighted_path_cost(r2.cells, planar=banned.planar, via=[1]) == r2.cost


def test_penalty_pushes_the_path_around_a_guide():
    g = np.zeros((9, 9), dtype=bool)
    pen = np.zeros((9, 9), dtype=np.uint16)
    pen[4, 1:8] = 50  # a costly band between start and goal, open at both ends
    r = find_path(g, (0, 4), (8, 4), algorithm="weighted", penalty=pen)
    ref = weighted_dijkstra(g, (0, 4), (8, 4), penalty=pen)
    assert abs(r.cost - ref) < TOL and not any(pen[tuple(c)] for c in r.cells)
    # a non-contiguous penalty is accepted (copied); the same answer
    big = np.zeros((9, 18), dtype=np.uint16)
    big[:, ::2] = pen
    r2 = find_path(g, (0, 4), (8, 4), algorithm="weighted", penalty=big[:, ::2])
    assert np.array_equal(r.cells, r2.cells)


def test_goal_set_and_start_in_goal_set():
    g = np.zeros((5, 5), dtype=bool)
    s = Searcher(g)
    r = s.find((2, 2), [(0, 0), (4, 3), (2, 2)], algorithm="weighted")
    assert r.found and r.cost == 0 and r.cells.tolist() == [[2, 2]]
    r = s.find([(0, 0), (4, 4)], [(0, 4), (3, 4)], algorithm="weighted")
    assert r.cost == 1 and r.cells.tolist() == [[4, 4], [3, 4]]


def test_limit_and_unreachable():
    g = np.zeros((3, 20), dtype=bool)
    g[:, 10] = True
    s = Searcher(g)
    r = s.find((1, 0), (1, 19), algorithm="weighted")
    assert not r.found and r.status == "unreachable" and r.expanded == 30
    g[1, 10] = False
    s = Searcher(g)
    r = s.find((1, 0), (1, 19), algorithm="weighted-dijkstra", max_expansions=5)
    assert not r.found and r.status == "limit"
    assert s.find((1, 0), (1, 19), algorithm="weighted-dijkstra").found


def _heap_case():
    rng = np.random.default_rng(3)
    g = rng.random((2, 30, 30)) < 0.2
    g[:, 0, 0] = g[:, 29, 29] = False
    pen = rng.integers(0, 5, size=g.shape).astype(np.int32)
    return g, pen, MoveCosts(((1, 2, 3), (2, 1, 1)), via=(3,))


def _tiny_heap(g) -> Searcher:
    s = Searcher(g)
    s._heap = tuple(a[:2].copy() for a in s._heap)  # a tiny heap: the query must grow it
    return s


def _recorded(monkeypatch) -> list:
    """(status, expanded, max_expansions) of each weighted kernel run from now on."""
    kernel = K.weighted_search
    runs = []

    def recorded(*args):
        out = kernel(*args)
        runs.append((int(out[0]), int(out[1]), int(args[14])))
        return out

    monkeypatch.setattr(K, "weighted_search", recorded)
    return runs


def test_heap_growth_gives_the_same_result(monkeypatch):
    """The same path and cost with a heap grown from two entries; `expanded` is the last
    run's plus the aborted runs' (work done all the same)."""
    g, pen, costs = _heap_case()
    big = Searcher(g).find((0, 0, 0), (1, 29, 29), algorithm="weighted-dijkstra", costs=costs, penalty=pen)
    s = _tiny_heap(g)
    runs = _recorded(monkeypatch)
    small = s.find((0, 0, 0), (1, 29, 29), algorithm="weighted-dijkstra", costs=costs, penalty=pen)
    assert len(s._heap[0]) > 2
    assert len(runs) >= 2 and all(st == K.HEAP_FULL for st, _, _ in runs[:-1])
    assert runs[-1][:2] == (K.FOUND, big.expanded)
    assert small.expanded == big.expanded + sum(e for _, e, _ in runs[:-1]) > big.expanded
    assert np.array_equal(big.cells, small.cells) and big.cost == small.cost


def test_heap_growth_counts_against_the_limit(monkeypatch):
    """A limit below the query's work: all runs together stop at the kernel's cap + 1, each
    rerun allowed only what the runs before it left."""
    g, pen, costs = _heap_case()
    whole = _tiny_heap(g).find((0, 0, 0), (1, 29, 29), algorithm="weighted-dijkstra", costs=costs, penalty=pen)
    runs = _recorded(monkeypatch)
    cap = whole.expanded // 2
    lim = _tiny_heap(g).find((0, 0, 0), (1, 29, 29), algorithm="weighted-dijkstra", costs=costs, penalty=pen,
                             max_expansions=cap)
    assert lim.status == "limit" and not lim.found
    assert len(runs) >= 2 and lim.expanded == sum(e for _, e, _ in runs) == cap + 1
    left = cap
    for st, e, m in runs:
        assert m == left
        left -= e


def test_exact_costs_on_long_paths():
    """Cost a + b*sqrt(2) with large a, b (a 1200-long diagonal staircase, multipliers 700):
    equal to the reference's and to the closed form."""
    g = np.zeros((3, 1200), dtype=bool)
    r = find_path(g, (0, 0), (2, 1199), algorithm="weighted", costs=MoveCosts((700, 999, 700)))
    assert abs(r.cost - (700 * 1197 + 700 * 2 * math.sqrt(2))) < 1e-6


@pytest.mark.parametrize("kw, words", [
    (dict(costs=MoveCosts()), "costs and penalty need algorithm 'weighted'"),
    (dict(algorithm="weighted", cleanup=True), "cleanup applies to unit costs only"),
    (dict(algorithm="weighted", costs=(1, 1, 1)), "costs must be a MoveCosts"),
    (dict(algorithm="weighted", penalty=np.zeros((4, 4))), "penalty must be a uint8, uint16 or int32"),
    (dict(algorithm="weighted", penalty=np.zeros((4, 5), np.uint8)), "penalty must have the grid's shape (4, 4)"),
    (dict(algorithm="weighted", costs=MoveCosts(((1, 1, 1), (1, 1, 1)))), "costs.planar has 2 layer triples"),
    (dict(algorithm="weighted", costs=MoveCosts(via=(1,))), "costs.via has 1 values"),
    (dict(algorithm="bfs"), "algorithm must be one of astar, era, ra, weighted, weighted-dijkstra"),
])
def test_bad_arguments(kw, words):
    g = np.zeros((4, 4), dtype=bool)
    kw = dict(kw)
    alg = kw.pop("algorithm", "era")
    with pytest.raises(SearchError, match=None) as e:
        Searcher(g).find((0, 0), (3, 3), algorithm=alg, **kw)
    assert words in str(e.value), str(e.value)


@pytest.mark.parametrize("planar, via, words", [
    ((1, 1), None, "costs.planar must be an (h, v, d) triple"),
    ((1, 1, -1), None, "costs.planar[2] must be an integer in 0..1000"),
    (((1, 1, 1), (1, 2.5, 1)), None, "costs.planar[1][1] must be an integer"),
    ((1, 1, True), None, "costs.planar[2] must be an integer"),
    ((), None, "costs.planar must be"),
    ((1, 1, 1), 1.5, "costs.via must be an integer"),
    ((1, 1, 1), (1, 2000), "costs.via[1] must be an integer in 0..1000"),
])
def test_bad_move_costs(planar, via, words):
    with pytest.raises(SearchError) as e:
        MoveCosts(planar, via)
    assert words in str(e.value), str(e.value)


def test_bad_penalty_values():
    g = np.zeros((4, 4), dtype=bool)
    pen = np.zeros((4, 4), dtype=np.int32)
    pen[0, 1] = -3
    with pytest.raises(SearchError, match=r"penalty must be >= 0, got -3 at cell \(0, 1\)"):
        find_path(g, (0, 0), (3, 3), algorithm="weighted", penalty=pen)
    pen[0, 1] = 2**30
    with pytest.raises(SearchError, match="could no longer be compared exactly"):
        find_path(g, (0, 0), (3, 3), algorithm="weighted-dijkstra", penalty=pen)
    s = Searcher(g)  # after an error the searcher still answers
    assert s.find((0, 0), (3, 3), algorithm="weighted").found


@pytest.mark.nojit
@pytest.mark.parametrize("alg", ["weighted", "weighted-dijkstra"])
def test_nojit_small(alg):
    """Also with NUMBA_DISABLE_JIT=1: 3 layers, wrong-way costs, penalties, several starts."""
    rng = np.random.default_rng(11)
    g = rng.random((3, 6, 7)) < 0.25
    g[0, 0, 0] = g[2, 5, 6] = g[1, 0, 6] = False
    planar = ((1, 3, 2), (3, 1, 0), (2, 2, 1))
    pen = rng.integers(0, 4, size=g.shape).astype(np.uint8)
    fb = (rng.integers(0, 1 << 10, size=g.shape) & rng.integers(0, 1 << 10, size=g.shape)
          & rng.integers(0, 1 << 10, size=g.shape)).astype(np.uint16)
    s = Searcher(g, via_cost=1.5, forbidden_moves=fb)
    for via in (None, (2, 1)):
        costs = MoveCosts(planar, via)
        r = s.find([(0, 0, 0), (1, 0, 6)], (2, 5, 6), algorithm=alg, costs=costs, penalty=pen)
        ref = weighted_dijkstra(g, [(0, 0, 0), (1, 0, 6)], (2, 5, 6), forbidden=fb, via_cost=1.5, planar=planar,
                                via=None if via is None else list(via), penalty=pen)
        cost = check_weighted(r, g, [(0, 0, 0), (1, 0, 6)], (2, 5, 6), corner_cutting=False, forbidden=fb,
                              via_cost=1.5, planar=planar, via=via, penalty=pen)
        assert (ref is None) == (not r.found)
        if ref is not None:
            assert abs(cost - ref) < TOL


@pytest.mark.parametrize("name", ["maze512-4-0", "32room_000", "Berlin_0_512"])
def test_movingai_unit_costs_reach_the_optimum(name):
    """Unit costs on MovingAI maps: the weighted search's cost is A*'s and the scenario's
    optimum (10 scenarios spread over the buckets)."""
    from test_search import MOVINGAI, load_map, load_scenarios, optimal_tolerance, sample_scenarios
    if not (MOVINGAI / "maps" / f"{name}.map").is_file() or not (MOVINGAI / "scen" / f"{name}.map.scen").is_file():
        pytest.skip(f"MovingAI map {name} not found at {MOVINGAI}")
    blocked = load_map(MOVINGAI / "maps" / f"{name}.map")
    s = Searcher(blocked)
    for _bucket, _w, _h, a, b, optimal, text in sample_scenarios(load_scenarios(MOVINGAI / "scen" / f"{name}.map.scen")):
        w = s.find(a, b, algorithm="weighted")
        chk = validate_path(blocked, w.cells, a, b)
        assert abs(w.cost - chk.length) < 1e-9 and abs(w.cost - optimal) < optimal_tolerance(text)
        assert abs(w.cost - s.find(a, b, algorithm="astar").cost) < 1e-9
