"""Bounded searches: each connection is searched in a window around the tree and its next
pin first, widened only when the goal is not found there (`Router._find`)."""

from __future__ import annotations

import numpy as np

import era_route as er
from era_route.router import WINDOW_MARGINS, Router, _Fence
from test_route import assert_consistent, grid_problems


def _design(wall: bool):
    obstacles = [{"rect": [4, 29.6, 200, 30.4]}] if wall else []  # a wall with a gap at the far left
    return er.load_design({
        "name": "detour", "die": [0, 0, 200, 60], "grid": {"pitch": 1.0},
        "rules": {"wire_width": 0.4, "spacing": 0.4},
        "obstacles": obstacles,
        "nets": [{"name": "far", "pins": [{"at": [100.5, 10.5]}, {"at": [100.5, 50.5]}]},
                 {"name": "near", "pins": [{"at": [150.5, 5.5]}, {"at": [154.5, 8.5]}]}],
    })


def test_window_widens_until_the_detour_fits():
    d = _design(wall=True)
    result = er.route(d)
    assert [n.status for n in result.nets] == ["routed", "routed"]
    assert_consistent(d, result)
    assert grid_problems(d, result) == []
    far = next(n for n in result.nets if n.name == "far")
    xs = [x for w in far.wires for x, _ in w.points]
    assert min(xs) < 4  # it went round the wall's end, far outside the pins' box
    router = Router(d)
    for i in router.order_idx:
        router.route_net(i)
    # "near" ends in the first window; "far" needs the whole grid (the gap is 96 nodes away)
    assert router.window_searches[0] == 1 and router.window_searches[-1] == 1
    unbounded = er.route(d, bounded=False)
    assert [n.status for n in unbounded.nets] == ["routed", "routed"]


def test_bounded_search_expands_less_on_an_open_die():
    d = _design(wall=False)
    bounded, unbounded = er.route(d), er.route(d, bounded=False)
    for b, u in zip(bounded.nets, unbounded.nets):
        assert b.status == u.status == "routed"
        assert b.expanded <= u.expanded
    # the short net is found in its window of a few hundred nodes, not the 12000-node grid
    near = next(n for n in bounded.nets if n.name == "near")
    assert near.expanded < 300


def test_fence_restores_the_grid_exactly():
    rng = np.random.default_rng(3)
    blocked = rng.random((2, 9, 11)) < 0.3
    before = blocked.copy()
    for r0, r1, c0, c1 in [(2, 5, 3, 8), (0, 9, 0, 11), (0, 4, 5, 11), (3, 9, 0, 2)]:
        with _Fence(blocked, r0, r1, c0, c1):
            ring = np.zeros_like(blocked)
            ring[:, max(r0 - 1, 0):r1 + 1, max(c0 - 1, 0):c1 + 1] = True
            ring[:, r0:r1, c0:c1] = False
            assert blocked[ring].all()  # the ring is blocked ...
            inside = np.zeros_like(blocked)
            inside[:, r0:r1, c0:c1] = True
            assert np.array_equal(blocked[inside], before[inside])  # ... and the window untouched
        assert np.array_equal(blocked, before)
    assert len(WINDOW_MARGINS) >= 2
