"""find_path keeps the last call's workspace per thread: later calls must give exactly what a
fresh Searcher gives, also when the caller changes the array in place between calls."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from era_route.errors import SearchError
from era_route.search import Searcher, clear_find_path_cache, find_path
from reference import dijkstra
from validate import check_result

pytestmark = pytest.mark.nojit

ALGS = ("era", "ra", "astar")


def same(a, b):
    assert a.found == b.found and a.expanded == b.expanded and a.status == b.status
    assert np.array_equal(a.cells, b.cells)


def fresh(blocked, s, g, **kw):
    alg = kw.pop("algorithm", "era")
    return Searcher(blocked, **kw).find(s, g, algorithm=alg)


@pytest.mark.parametrize("alg", ALGS)
def test_in_place_changes_are_seen(alg):
    rng = np.random.default_rng(5)
    g = rng.random((9, 11)) < 0.25
    g[0, 0] = g[8, 10] = False
    clear_find_path_cache()
    for step in range(12):
        r = find_path(g, (0, 0), (8, 10), algorithm=alg)
        same(r, fresh(g, (0, 0), (8, 10), algorithm=alg))
        d = dijkstra(g, (0, 0), (8, 10))
        assert r.found == (d is not None)
        if r.found:
            check_result(r, g, (0, 0), (8, 10))
            assert r.length >= d - 1e-9
            assert alg != "astar" or abs(r.length - d) < 1e-9
        # change the same array in place: block a cell of the path (never an end), or free one
        if r.found and len(r.cells) > 2:
            c = r.cells[len(r.cells) // 2]
            g[c[0], c[1]] = True
        else:
            g[rng.integers(9), rng.integers(11)] = False
            g[0, 0] = g[8, 10] = False


def test_options_and_shapes_change():
    rng = np.random.default_rng(7)
    grids = [rng.random((7, 8)) < 0.2, rng.random((8, 7)) < 0.2, rng.random((2, 6, 6)) < 0.2]
    for g in grids:
        g.reshape(-1)[0] = g.reshape(-1)[-1] = False
    clear_find_path_cache()
    for rep in range(2):
        for g in grids:
            end = tuple(n - 1 for n in g.shape)
            start = (0,) * g.ndim
            for cc in (False, True):
                for via in (1.0, 2.5):
                    for alg in ALGS:
                        kw = dict(corner_cutting=cc, via_cost=via, algorithm=alg)
                        same(find_path(g, start, end, **kw), fresh(g, start, end, **kw))


def test_new_array_same_shape_and_forbidden_moves():
    clear_find_path_cache()
    a = np.zeros((5, 5), bool)
    b = a.copy()
    b[1:, 2] = True
    r1 = find_path(a, (4, 0), (4, 4))
    r2 = find_path(b, (4, 0), (4, 4))
    same(r2, fresh(b, (4, 0), (4, 4)))
    assert r2.length > r1.length
    fb = np.zeros((5, 5), np.uint16)
    fb[4, 0] = 0xFF  # no planar move out of the start
    assert not find_path(a, (4, 0), (4, 4), forbidden_moves=fb).found
    same(find_path(a, (4, 0), (4, 4)), r1)  # the cached workspace has no forbidden moves


def test_errors_still_raised():
    g = np.zeros((3, 3), bool)
    find_path(g, (0, 0), (2, 2))
    with pytest.raises(SearchError):
        find_path(g, (0, 0), (2, 2), via_cost=True)
    with pytest.raises(SearchError):
        find_path(g, (0, 0), (2, 2), via_cost=float("nan"))
    with pytest.raises(SearchError):
        find_path(g.astype(np.uint8), (0, 0), (2, 2))
    g[1, 1] = True
    with pytest.raises(SearchError):
        find_path(g, (0, 0), (1, 1))  # the goal was blocked in place
    g[1, 1] = False
    same(find_path(g, (0, 0), (2, 2)), fresh(g, (0, 0), (2, 2)))


def test_threads_have_their_own_workspace():
    rng = np.random.default_rng(11)
    grids = []
    for i in range(4):
        g = rng.random((12, 12)) < 0.3
        g[0, 0] = g[11, 11] = False
        grids.append(g)
    want = [fresh(g, (0, 0), (11, 11)) for g in grids]
    bad = []

    def work(i):
        for rep in range(30):
            r = find_path(grids[i], (0, 0), (11, 11))
            if r.expanded != want[i].expanded or not np.array_equal(r.cells, want[i].cells):
                bad.append(i)

    ts = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert not bad
