"""Free-space labels (`floodk.label_free`, `floodk.merge_box`, `floodk.joined`,
`era_route.components`): the labels against components found by a plain flood, before and
after a box of the grid is freed, `joined` against a flood of its own graph and against the
search kernel itself (False only where the kernel finds no path), and the router: a
connection the labels put apart fails as its search would, at no search cost, and a wire
taken out joins the labels it separated."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

import era_route as er
import era_route.components as components
from era_route.floodk import joined, label_free, merge_box
from era_route.grid import DIRS, DOWN, UP
from era_route.router import Router
from era_route.search import Searcher
from test_floodk import random_window


def _steps(shape):
    """(layer, row, col) -> the ten neighbours with the move number of each step."""
    L, R, C = shape
    def around(lay, r, c):
        for k in range(8):
            nr, nc = r + int(DIRS[k, 0]), c + int(DIRS[k, 1])
            if 0 <= nr < R and 0 <= nc < C:
                yield k, (lay, nr, nc)
        if lay + 1 < L:
            yield UP, (lay + 1, r, c)
        if lay > 0:
            yield DOWN, (lay - 1, r, c)
    return around


def _opposite(k: int) -> int:
    return (k + 4) % 8 if k < 8 else 17 - k


def labelled_step(hard, owner, fb, cc, a, k, b) -> bool:
    """The step of `label_free`'s docstring, from node a by move k to node b."""
    free = lambda n: not hard[n] and owner[n] == 0  # noqa: E731
    if not (free(a) and free(b)):
        return False
    if (fb[a] >> k) & 1 and (fb[b] >> _opposite(k)) & 1:
        return False
    if k < 8 and k & 1 and not cc:
        lay, r, c = a
        if hard[lay, b[1], c] or hard[lay, r, b[2]]:
            return False
    return True


def flood_components(hard, owner, fb, cc) -> dict:
    """node -> component number, by breadth-first floods over `labelled_step`."""
    around = _steps(hard.shape)
    comp: dict = {}
    for start in zip(*np.nonzero(~hard & (owner == 0))):
        start = tuple(int(v) for v in start)
        if start in comp:
            continue
        comp[start] = len(comp)
        queue = deque([start])
        while queue:
            a = queue.popleft()
            for k, b in around(*a):
                if b not in comp and labelled_step(hard, owner, fb, cc, a, k, b):
                    comp[b] = comp[start]
                    queue.append(b)
    return comp


def random_grid(seed: int):
    """(hard, owner, forbidden, corner_cutting): a random window with some nodes reserved
    by pins of nets 1..3 (owner = net + 1)."""
    rng = np.random.default_rng(seed)
    free, fb = random_window(rng, 0.1)
    fb &= rng.integers(0, 1 << 10, size=fb.shape).astype(np.uint16)  # fewer forbidden moves
    owner = np.where(rng.random(free.shape) < 0.15, rng.integers(1, 4, size=free.shape), 0).astype(np.int16)
    return ~free, owner, fb, bool(rng.integers(0, 2))


def same_partition(labels, alias, comp) -> bool:
    """Whether the label sets (each label's root in `alias`) are exactly the components."""
    def root(a):
        while alias[a] != a:
            a = alias[a]
        return a
    pairs = {(root(int(labels[n])), c) for n, c in comp.items()}
    return len(pairs) == len(set(comp.values())) == len({p[0] for p in pairs})


@pytest.mark.parametrize("seed", range(40))
def test_labels_are_the_components(seed):
    hard, owner, fb, cc = random_grid(seed)
    labels, count = label_free(hard, owner, fb, cc)
    assert labels.shape == hard.shape and labels.dtype == np.int32
    assert ((labels > 0) == (~hard & (owner == 0))).all()
    assert set(np.unique(labels[labels > 0]).tolist()) == set(range(1, count + 1))
    assert same_partition(labels, np.arange(count + 1), flood_components(hard, owner, fb, cc))


@pytest.mark.parametrize("seed", range(40))
def test_a_freed_box_joins_the_labels_as_the_components(seed):
    hard, owner, fb, cc = random_grid(seed)
    labels, count = label_free(hard, owner, fb, cc)
    rng = np.random.default_rng(500 + seed)
    L, R, C = hard.shape
    r0, c0 = int(rng.integers(0, R)), int(rng.integers(0, C))
    r1, c1 = int(rng.integers(r0 + 1, R + 1)), int(rng.integers(c0 + 1, C + 1))
    box = (slice(None), slice(r0, r1), slice(c0, c1))
    was = hard[box].copy(), fb[box].copy()
    hard[box] &= rng.random(hard[box].shape) < 0.3  # nodes freed, moves allowed, in the box only
    fb[box] &= rng.integers(0, 1 << 10, size=fb[box].shape).astype(np.uint16)
    alias = np.arange(count + 1 + hard.size, dtype=np.int32)
    count = merge_box(labels, alias, count, hard, owner, fb, cc, r0, r1, c0, c1, *was)
    assert ((labels > 0) >= (~hard & (owner == 0))).all()
    assert same_partition(labels, alias, flood_components(hard, owner, fb, cc))


def joined_reference(hard, owner, fb, cc, own_id, starts, goal) -> bool:
    """A flood of `joined`'s graph: labelled steps, and any step from or to a node of
    net own_id's reservations that is not hard blocked."""
    around = _steps(hard.shape)
    own = lambda n: not hard[n] and owner[n] == own_id  # noqa: E731
    seen = set(starts)
    queue = deque(starts)
    while queue:
        a = queue.popleft()
        if a == goal:
            return True
        for k, b in around(*a):
            if b in seen:
                continue
            if (own(a) and (own(b) or (not hard[b] and owner[b] == 0))) or own(b) and not hard[a] and owner[a] == 0 \
                    or labelled_step(hard, owner, fb, cc, a, k, b):
                seen.add(b)
                queue.append(b)
    return False


@pytest.mark.parametrize("seed", range(60))
def test_joined_is_its_graph_and_never_below_the_search(seed):
    hard, owner, fb, cc = random_grid(seed)
    rng = np.random.default_rng(1000 + seed)
    own_id = int(rng.integers(1, 4))
    # what net own_id's search sees: the others' reservations blocked, its own free
    blocked = hard | ((owner != 0) & (owner != own_id))
    cand = np.argwhere(~blocked)
    if len(cand) < 2:
        pytest.skip("no two free nodes")
    pick = rng.choice(len(cand), size=min(len(cand), int(rng.integers(2, 5))), replace=False)
    nodes = [tuple(int(v) for v in cand[p]) for p in pick]
    starts, goal = nodes[:-1], nodes[-1]
    labels, count = label_free(hard, owner, fb, cc)
    alias = np.arange(count + 1 + hard.size, dtype=np.int32)
    if seed % 2:  # labels joined after a freed box, as the router keeps them
        box = (slice(None), slice(0, hard.shape[1] // 2 + 1), slice(None))
        was = hard[box].copy(), fb[box].copy()
        hard[box] &= rng.random(hard[box].shape) < 0.5
        blocked = hard | ((owner != 0) & (owner != own_id))
        count = merge_box(labels, alias, count, hard, owner, fb, cc, 0, hard.shape[1] // 2 + 1, 0, hard.shape[2], *was)
    mine = np.sort(np.flatnonzero(~hard & (owner == own_id))).astype(np.int64)
    flat = np.array([np.ravel_multi_index(s, hard.shape) for s in starts], dtype=np.int64)
    got = joined(labels, alias, mine, flat, int(np.ravel_multi_index(goal, hard.shape)))
    assert got == joined_reference(hard, owner, fb, cc, own_id, starts, goal)
    found = Searcher(blocked, corner_cutting=cc, forbidden_moves=fb).find(np.array(starts), goal).found
    assert got or not found  # False only where the kernel finds no path


def _gap_design(n_long: int = 4) -> er.Design:
    """One layer cut by a wall with a one-track gap; the short net "a" routes through the
    gap first, and the long nets across the wall then have no way."""
    nets = [{"name": "a", "pins": [{"at": [55.5, 30.5]}, {"at": [65.5, 30.5]}]}]
    for k in range(n_long):
        nets.append({"name": f"b{k}", "pins": [{"at": [20.5, 5.5 + 12 * k]}, {"at": [100.5, 55.5 - 12 * k]}]})
    return er.load_design({
        "name": "gap", "die": [0, 0, 120, 60], "grid": {"pitch": 1.0},
        "rules": {"wire_width": 0.4, "spacing": 0.4},
        "obstacles": [{"rect": [58, 0, 62, 29.8]}, {"rect": [58, 31.2, 62, 60]}],
        "nets": nets,
    })


def _route_all(d: er.Design) -> Router:
    router = Router(d)
    for i in router.order_idx:
        router.route_net(i)
    return router


def test_failed_searches_pay_for_labels_that_prove_the_rest(monkeypatch):
    d = _gap_design()
    router = _route_all(d)
    res = [router.results[i] for i in router.order_idx]
    assert [r.name for r in res][0] == "a" and res[0].status == "routed"
    assert all(r.status == "failed" and "no path" in r.reason for r in res[1:])
    grid = int(np.prod(router.shape))
    # the failures expand (a few thousand nodes each) until they have paid for one labelling
    # (a grid's worth); the connection after that is proved apart without a search
    paid = [r.expanded for r in res[1:]]
    k = next(j for j in range(len(paid)) if sum(paid[:j]) >= components.LABEL_WORK * grid)
    assert router.components.labellings == 1 and router.components.proved == len(paid) - k
    assert all(e > 0 for e in paid[:k]) and all(e == 0 for e in paid[k:])
    # the same results as without labels, but for the work
    monkeypatch.setattr(components, "LABEL_WORK", float("inf"))
    plain = _route_all(d)
    assert plain.components.labellings == 0
    for i in range(len(d.nets)):
        a, b = router.results[i], plain.results[i]
        assert (a.status, a.reason, a.length) == (b.status, b.reason, b.length)
        assert a.expanded <= b.expanded


def test_a_wire_taken_out_joins_the_labels(monkeypatch):
    monkeypatch.setattr(components, "LABEL_WORK", 0.0)  # label at the first failed window
    d = _gap_design(n_long=1)
    router = _route_all(d)
    a, b = (next(i for i, n in enumerate(d.nets) if n.name == name) for name in ("a", "b0"))
    assert router.results[b].status == "failed" and router.components.proved == 1
    monkeypatch.setattr(components, "LABEL_WORK", float("inf"))  # no labels made afresh
    router._uncommit(a)  # the gap is open again
    assert router.route_net(b).status == "routed" and router.components.labellings == 1
    # not joined, the labels of the grid with a's wire would have refused b its way
    monkeypatch.setattr(components, "LABEL_WORK", 0.0)
    router = _route_all(d)
    monkeypatch.setattr(components, "LABEL_WORK", float("inf"))
    monkeypatch.setattr(components.Components, "freed", lambda self, boxes, was: None)
    router._uncommit(a)
    assert router.route_net(b).status == "failed" and router.components.proved == 2


def test_a_trial_put_back_puts_the_labels_back(monkeypatch):
    monkeypatch.setattr(components, "LABEL_WORK", 0.0)
    d = _gap_design(n_long=1)
    router = _route_all(d)
    a, b = (next(i for i, n in enumerate(d.nets) if n.name == name) for name in ("a", "b0"))
    monkeypatch.setattr(components, "LABEL_WORK", float("inf"))  # no labels made afresh
    comp = router.components
    before = (comp.labels.copy(), comp.alias[:comp.count + 1].copy(), comp.count)
    for undo in (True, False):
        paths = router.paths[a]
        with comp.trial() as mark:  # as rip-up's checks do: a out, then back exactly
            router._uncommit(a)
            router._commit(paths)
            router._register(a, paths)
            if undo:
                mark.undo()
        res = router.route_net(b)
        assert res.status == "failed"
        if undo:  # the labels as before: b is proved apart without a search
            assert (comp.labels == before[0]).all() and comp.count == before[2]
            assert (comp.alias[:comp.count + 1] == before[1]).all()
            assert res.expanded == 0
        else:  # joined across the gap while a was out, they no longer prove it
            assert res.expanded > 0


def test_the_report_says_what_the_labels_proved():
    from era_route.outputs import report_dict

    result = er.route(_gap_design(), ripup=False)
    got = report_dict(result)["expansions"]["proved_apart"]
    assert got == {"connections": 1, "labellings": 1}  # as the router's own run above
    assert report_dict(er.route(_gap_design(n_long=0)))["expansions"]["proved_apart"] == \
        {"connections": 0, "labellings": 0}


@pytest.mark.parametrize("side", ["left", "right"])
def test_a_freed_corner_joins_the_diagonal_past_it(side):
    """p and q are diagonal neighbours, walled in. Of the two corners their diagonal passes,
    one is free from the start and the other, x, is freed later, and neither has a move to or
    from p or q: so only the diagonal p-q, which x's being free now allows (no corner
    cutting), joins them. x has p on its left (move 7, p to q) or on its right (move 5)."""
    hard = np.ones((1, 4, 4), dtype=bool)
    fb = np.zeros(hard.shape, dtype=np.uint16)
    everything = (1 << 10) - 1
    if side == "left":  # p = x's west, q = x's north
        p, q, x, other = (0, 2, 1), (0, 1, 2), (0, 2, 2), (0, 1, 1)
        fb[p] |= 1 << 0 | 1 << 6  # towards x and the other corner
        fb[q] |= 1 << 2 | 1 << 4
    else:  # p = x's east, q = x's north
        p, q, x, other = (0, 2, 2), (0, 1, 1), (0, 2, 1), (0, 1, 2)
        fb[p] |= 1 << 4 | 1 << 6
        fb[q] |= 1 << 2 | 1 << 0
    hard[p] = hard[q] = hard[other] = False
    fb[other] = everything
    owner = np.zeros(hard.shape, dtype=np.int16)
    labels, count = label_free(hard, owner, fb, False)
    assert labels[p] != labels[q]
    r, c = x[1], x[2]
    was = hard[:, r:r + 1, c:c + 1].copy(), fb[:, r:r + 1, c:c + 1].copy()
    hard[x], fb[x] = False, everything  # only x changes, inside its box
    alias = np.arange(count + 10, dtype=np.int32)
    merge_box(labels, alias, count, hard, owner, fb, False, r, r + 1, c, c + 1, *was)
    comp = flood_components(hard, owner, fb, False)
    assert comp[p] == comp[q]  # the plain flood joins them by the diagonal ...
    assert same_partition(labels, alias, comp)  # ... and so do the labels
