"""A small subset that is meaningful with NUMBA_DISABLE_JIT=1 (kernels as plain Python):

    NUMBA_DISABLE_JIT=1 PYTHONPATH=. pytest -m nojit tests/test_nojit.py

Also runs (compiled) with the rest of the suite. Tiny grids only.
"""

from __future__ import annotations

import numpy as np
import pytest

from era_route.search import Searcher, find_path
from reference import dijkstra
from validate import ROOT2, check_cost, check_result

pytestmark = pytest.mark.nojit

ALGS = ("era", "ra", "astar")
TOL = 1e-9


def small_maze():
    g = np.zeros((6, 7), dtype=bool)
    g[1, 1:6] = True
    g[3, 0:5] = True
    g[4, 5] = True
    return g


@pytest.mark.parametrize("alg", ALGS)
def test_open_grid(alg):
    g = np.zeros((4, 5), dtype=bool)
    r = find_path(g, (0, 0), (3, 4), algorithm=alg)
    chk = check_result(r, g, (0, 0), (3, 4))
    assert r.found and abs(chk.length - (1 + 3 * ROOT2)) < TOL  # all three are optimal here


@pytest.mark.parametrize("alg", ALGS)
@pytest.mark.parametrize("cc", [False, True])
def test_small_maze(alg, cc):
    g = small_maze()
    ref = dijkstra(g, (0, 0), (5, 6), corner_cutting=cc)
    r = find_path(g, (0, 0), (5, 6), algorithm=alg, corner_cutting=cc)
    check_result(r, g, (0, 0), (5, 6), corner_cutting=cc)
    assert r.found
    check_cost(alg, r.cost, ref, TOL)


def test_era_equals_ra_and_searcher_reuse():
    g = small_maze()
    s = Searcher(g)
    for start, goal in [((0, 0), (5, 6)), ((5, 0), (0, 6)), ((2, 3), (2, 3)), ((4, 0), (0, 0))]:
        era = s.find(start, goal, algorithm="era")
        ra = s.find(start, goal, algorithm="ra")
        fresh = find_path(g, start, goal, algorithm="era")
        for r in (era, ra, fresh):
            check_result(r, g, start, goal)
        assert np.array_equal(era.cells, ra.cells)
        assert np.array_equal(era.cells, fresh.cells)


@pytest.mark.parametrize("alg", ALGS)
def test_three_d_via_bridge(alg):
    g = np.zeros((2, 3, 5), dtype=bool)
    g[0, :, 2] = True
    g[1] = True
    g[1, 1, 1:4] = False
    for via in (0.0, 1.5):
        r = find_path(g, (0, 1, 0), (0, 1, 4), algorithm=alg, via_cost=via)
        chk = check_result(r, g, (0, 1, 0), (0, 1, 4), via_cost=via)
        assert r.found and chk.vias == 2
        ref = dijkstra(g, (0, 1, 0), (0, 1, 4), via_cost=via)
        assert abs(ref - (4 + 2 * via)) < TOL
        if alg == "astar":
            assert abs(r.cost - ref) < TOL


@pytest.mark.parametrize("alg", ALGS)
def test_three_d_goal_column(alg):
    """Nodes right below the goal on another layer get expanded (the 29th ERA* case)."""
    g = np.zeros((3, 3, 2), dtype=bool)
    g[0, 1, 0] = True
    fb = np.zeros(g.shape, dtype=np.uint16)
    fb[0, 2, 1] = 928
    fb[1, 1, 1] = 100
    r = find_path(g, (0, 0, 1), (2, 2, 1), algorithm=alg, forbidden_moves=fb)
    check_result(r, g, (0, 0, 1), (2, 2, 1), forbidden=fb)
    ref = dijkstra(g, (0, 0, 1), (2, 2, 1), forbidden=fb)
    if alg == "astar":
        assert abs(r.cost - ref) < TOL
    ra = find_path(g, (0, 0, 1), (2, 2, 1), algorithm="ra", forbidden_moves=fb)
    assert np.array_equal(r.cells, ra.cells) or alg == "astar"


@pytest.mark.parametrize("alg", ALGS)
def test_forbidden_mask(alg):
    g = np.zeros((3, 3), dtype=bool)
    fb = np.zeros((3, 3), dtype=np.uint16)
    fb[1, 1] = 1 << 1  # no (dr, dc) = (+1, +1) out of the centre
    r = find_path(g, (1, 1), (2, 2), algorithm=alg, forbidden_moves=fb)
    chk = check_result(r, g, (1, 1), (2, 2), forbidden=fb)
    assert r.found and len(r.cells) == 3 and abs(chk.length - 2) < TOL
    fb[1, 1] = 0x3FF & ~(1 << 1)  # only that move left
    r = find_path(g, (1, 1), (2, 2), algorithm=alg, forbidden_moves=fb)
    check_result(r, g, (1, 1), (2, 2), forbidden=fb)
    assert r.cells.tolist() == [[1, 1], [2, 2]]


@pytest.mark.parametrize("alg", ALGS)
def test_several_starts(alg):
    g = small_maze()
    starts = [(0, 0), (5, 0), (2, 6)]
    best = min(dijkstra(g, s, (4, 6)) for s in starts)
    r = find_path(g, starts, (4, 6), algorithm=alg)
    check_result(r, g, starts, (4, 6))
    check_cost(alg, r.cost, best, TOL)


@pytest.mark.parametrize("alg", ALGS)
def test_unreachable_and_limit(alg):
    g = np.zeros((4, 4), dtype=bool)
    g[:, 2] = True
    r = find_path(g, (0, 0), (3, 3), algorithm=alg)
    check_result(r, g, (0, 0), (3, 3))
    assert not r.found and r.status == "unreachable"
    r = find_path(np.zeros((6, 6), bool), (0, 0), (5, 5), algorithm=alg, max_expansions=2)
    assert not r.found and r.status == "limit"
