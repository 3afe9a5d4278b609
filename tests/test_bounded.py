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


def test_a_walled_in_goal_is_proved_unreachable_without_a_flood():
    """The goal pin sits in a closed ring of obstacles: every window fails, and the search
    from the goal exhausts its pocket of a few nodes, so the whole grid is never searched
    (unbounded: the search floods all of the free grid before it gives up)."""
    ring = [[150, 150, 160, 151], [150, 159, 160, 160], [150, 151, 151, 159], [159, 151, 160, 159]]
    d = er.load_design({
        "name": "pocket", "die": [0, 0, 300, 300], "grid": {"pitch": 1.0},
        "rules": {"wire_width": 0.4, "spacing": 0.4},
        "obstacles": [{"rect": r} for r in ring],
        "nets": [{"name": "shut", "pins": [{"at": [10.5, 10.5]}, {"at": [155.5, 155.5]}]}],
    })
    router = Router(d)
    res = router.route_net(0)
    assert res.status == "failed" and "no path" in res.reason
    assert router.walled_in == 1 and router.window_searches[-1] == 0
    flood = er.route(d, bounded=False, ripup=False).nets[0]
    assert flood.status == "failed"
    pocket = 7 * 7  # the free nodes inside the ring (clear of its walls)
    first = (155 + 73 + 1) ** 2  # the first window: the pins' box grown by half its span, clipped to the die
    assert flood.expanded > 80000 and res.expanded <= first + pocket
    # what it costs beyond the first window: the pocket
    router._release(0, True)  # the net's own pins free, as while it routes
    probe = router.searcher.find(np.array([0, 155, 155]), np.array([0, 10, 10]))
    assert probe.status == "unreachable" and probe.expanded <= pocket


def _ring_design(walls: int) -> er.Design:
    """The net's first pin (where its tree starts) inside a ring of obstacles, of which the
    first `walls` of four sides stand."""
    ring = [[150, 150, 160, 151], [150, 159, 160, 160], [150, 151, 151, 159], [159, 151, 160, 159]]
    return er.load_design({
        "name": "pocket", "die": [0, 0, 300, 300], "grid": {"pitch": 1.0},
        "rules": {"wire_width": 0.4, "spacing": 0.4},
        "obstacles": [{"rect": r} for r in ring[:walls]],
        "nets": [{"name": "shut", "pins": [{"at": [155.5, 155.5]}, {"at": [10.5, 10.5]}]}],
    })


def test_a_walled_in_tree_is_proved_unreachable_at_the_cost_of_its_pocket():
    """The search in the first window exhausts the tree's pocket without reaching the
    window's edge, which proves that no wider search can help, so nothing else is searched
    (before: the windows, a search from the goal over half the grid, then the whole grid)."""
    router = Router(_ring_design(4))
    res = router.route_net(0)
    assert res.status == "failed" and "no path" in res.reason
    pocket = 7 * 7
    assert router.walled_in >= 1 and sum(router.window_searches) == 0
    assert 0 < res.expanded <= 2 * pocket  # the pocket, searched once and once more from its escaping nodes
    # with one wall gone the tree reaches the window's edge: not walled in, and it routes
    router = Router(_ring_design(3))
    assert router.route_net(0).status == "routed" and router.walled_in == 0
