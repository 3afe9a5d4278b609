"""Rip-up and reroute: passes over the failed nets, ripping up the routed nets in each one's
way and keeping an attempt only when more nets end up routed (see `ripup`). Part of the
router: it works on the `Router`'s grid and results through its commit / uncommit.
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from typing import TYPE_CHECKING, Callable, Iterator

import numpy as np

from .diagnose import crossing_blockers, explain, wire_free_routes
from .floodk import pocket
from .result import RipupSummary

if TYPE_CHECKING:
    from .components import _Mark
    from .router import Router

RIPUP_FLOOR = 1000  # nodes: the least work a net counts for (in the budget too, router.py)
# the windows (of the router's WINDOW_MARGINS) a rip-up trial's search may take: all of
# them, but never the whole grid (unless a window covers it)
RIPUP_WINDOWS = 3
# a check of `rip_sets` (does f route with one blocker removed?) expands at most this many
# times f's wire-free route (at least RIPUP_FLOOR): a way it finds only beyond is a detour
RIPUP_CHECK_EFFORT = 32
# the fewest-crossings search (`rip_sets`) expands at most this many times a check's cap:
# the weighted search with wires priced explores more than a plain one (ispd18_test1's
# 33-pin nets need 1.04-1.4 times a check's cap), and it stands in for all the checks
RIPUP_CROSS_EFFORT = 4
# the window (the unreached pin's nodes grown by this many rows and columns, every layer) in
# which `could_free` looks for the pin's pocket of free space
POCKET_MARGIN = 64


def _work(router: "Router") -> int:
    return router.total_expanded + router.diagnose_expanded


@contextmanager
def limits(router: "Router", work: int | None, windows: int | None) -> Iterator[None]:
    """Within the `with`, every search of the router expands at most `work` nodes in all
    (None: no limit; `Router._search`), and none goes beyond the first `windows` windows
    around its connection (`Router._find`; None: all of them, then the whole grid). The
    previous limits come back after; within an outer `limits`, the inner work limit is
    at most what the outer one has left, and uses it up as it goes."""
    outer, saved_windows = router.work_left, router.max_windows
    inner = work if outer is None else outer if work is None else min(work, outer)
    router.work_left, router.max_windows = inner, windows
    try:
        yield
    finally:  # inside an outer limit: what the inner one used is used of it too
        router.work_left = None if outer is None else outer - (inner - router.work_left)
        router.max_windows = saved_windows


def net_cap(router: "Router", f: int, hit: list[int], net_effort: float) -> int:
    """The nodes failed net f's trials may expand: `net_effort` times the work of the nets
    involved, as the trials search them (`rip_sets` searches f once per net of `hit` and
    once more for its fewest-crossings route; each attempt routes f and reroutes the nets
    it ripped, and may do both once more the other way round): (len(hit) + 1) times f's
    latest route (a failed one: what a search of f that fails costs) plus the current
    routes of the nets in its way, each counted at least RIPUP_FLOOR. (The same cap as
    before those two were added: they share it with the rest.)"""
    own = max(router.results[f].expanded, RIPUP_FLOOR)
    others = sum(max(router.results[j].expanded, RIPUP_FLOOR) for j in hit)
    return int(net_effort * ((len(hit) + 1) * own + others))


def ripup(router: "Router", passes: int, deadline: float | None = None, budget: int | None = None,
          phase: Callable[[str, int, int], None] | None = None,
          net_effort: float | None = None) -> RipupSummary:
    """Rip-up and reroute: passes over the failed nets, the cheapest first (by what a
    search of each costs: its latest, failed, route and its wire-free route; ties in routing
    order), so that a budget that runs out stops at the costliest.

    For a failed net f, routed nets in its way are ripped up (first those in the way of its
    fewest-crossings route; then each one of those in its wire-free route's way, `explain`,
    whose removal alone lets f route; then all of the latter; see `rip_sets`); f is
    routed, then they are rerouted in routing order (or, when they cannot, the other way
    round, see `attempt`). An attempt is kept only if more of these nets are routed than
    before; otherwise the grid and the results go back exactly as they were. So the
    number of routed nets only grows and nothing can cycle; an attempt (f, the same nets
    ripped) is never tried twice; a pass that keeps no attempt ends the loop.

    `budget` caps the nodes expanded by rip-up as a whole (diagnosis, checks and
    attempts): no new failed net is taken up once it is spent (stopped "budget"), so the
    run ends in work proportional to the budget, and deterministically (unlike `deadline`).
    `phase(label, done, total)` is told each pass's progress over its failed nets.

    `net_effort` bounds each failed net on its own: its trials (the checks of `rip_sets`
    and the attempts) expand at most `net_cap` nodes, and never more than the budget has
    left, and every search in them stays within the first RIPUP_WINDOWS windows around
    its connection (`Router._find`: no goal-side probe of half the grid, no whole-grid
    search). The wire-free routes are searched under the budget's rest too, so `work`
    never exceeds `budget`. Each check is capped at RIPUP_CHECK_EFFORT times f's
    wire-free route, and an attempt stops at its first reroute that fails. None: no
    per-net limit, and searches may take the whole grid; the budget is then checked only
    between trials, which can overrun it.
    """
    stats = RipupSummary(enabled=True, budget=budget or 0, net_effort=net_effort)
    start = _work(router)
    nets = router.design.nets
    tried: set[tuple[int, tuple[int, ...]]] = set()
    ripped = [0] * len(nets)
    rank = {net: k for k, net in enumerate(router.order_idx)}
    stopped = None
    while stopped is None:
        failed = [i for i in router.order_idx if router.results[i].status != "routed"]
        if not failed:
            stopped = "done"
        elif stats.passes == passes:
            stopped = "passes"
        if stopped is not None:
            break
        stats.passes += 1
        kept = False
        label = f"rip-up pass {stats.passes}: {len(failed)} failed net{'s' if len(failed) > 1 else ''}"
        if phase is not None:
            phase(label, 0, len(failed))
        with limits(router, _left(router, start, budget, net_effort), None):
            wire_free_routes(router, failed)
        failed.sort(key=lambda f: (max(router.results[f].expanded, RIPUP_FLOOR) + router.ghost_work.get(f, 0),
                                   rank[f]))
        for k, f in enumerate(failed):
            if phase is not None and k:
                phase(label, k, len(failed))
            if router.results[f].status == "routed":
                continue
            if deadline is not None and time.perf_counter() > deadline:
                stopped = "time"
                break
            if budget is not None and _work(router) - start >= budget:
                stopped = "budget"
                break
            with limits(router, _left(router, start, budget, net_effort), None):
                hit = explain(router, f)
            if not hit:
                continue
            left = _left(router, start, budget, net_effort)
            cap = None if net_effort is None else net_cap(router, f, hit, net_effort)
            if cap is not None and (left is None or cap < left):
                left = cap
            check = None if net_effort is None else \
                RIPUP_CHECK_EFFORT * max(router.ghost_work.get(f, 0), RIPUP_FLOOR)
            w0 = _work(router)
            with limits(router, left, None if net_effort is None else RIPUP_WINDOWS):
                for rip, way in rip_sets(router, f, hit, check):
                    if (f, rip) in tried:
                        continue
                    if budget is not None and _work(router) - start >= budget:
                        break  # the check before the next net says so
                    if router.work_left is not None and router.work_left <= 1:
                        break  # f's own limit: its trials end here
                    tried.add((f, rip))
                    stats.attempts += 1
                    for j in rip:
                        ripped[j] += 1
                    if attempt(router, f, list(rip), rank, net_effort is not None, way):
                        stats.accepted += 1
                        kept = True
                        break
                capped = router.work_left is not None and router.work_left <= 1
            name = nets[f].name
            stats.work_by_net[name] = stats.work_by_net.get(name, 0) + _work(router) - w0
            stats.capped += capped
        if phase is not None:
            phase(label, len(failed), len(failed))
        if stopped is None and not kept:
            stopped = "done"
    stats.stopped = stopped
    stats.work = _work(router) - start
    stats.work_by_net = dict(sorted(stats.work_by_net.items()))
    stats.ripped = {nets[j].name: ripped[j] for j in sorted(range(len(nets)), key=lambda j: nets[j].name)
                    if ripped[j]}
    for j, r in enumerate(router.results):
        r.ripped = ripped[j]
    return stats

def _left(router: "Router", start: int, budget: int | None, net_effort: float | None) -> int | None:
    """What the budget has left for the searches (None: no limit, or no per-net limits,
    whose run checks the budget only between trials)."""
    if budget is None or net_effort is None:
        return None
    return max(budget - (_work(router) - start), 0)


def rip_sets(router: "Router", f: int, hit: list[int], check_cap: int | None = None, crossing: bool = True):
    """(set, way) of the sets of routed nets to rip up for failed net f, in the order to
    try them, each with a route of f that ripping the set clears (its paths): first, with
    `crossing`, the nets in the way of f's route that crosses as few wires as it can
    (`crossing_blockers`, of at most RIPUP_CROSS_EFFORT times `check_cap` nodes if
    given), where those are not `hit` itself; then each single net of `hit` whose removal
    alone lets f route (checked by a search on the grid without that net's wires, of at
    most `check_cap` nodes if given; only the nets that `could_free` keeps, nearest to the
    pin f could not reach first, `nearest_first`); then all of `hit`, with f's wire-free
    route.
    (`ripup` skips a set it has tried for f before.) The one fewest-crossings search comes
    first because it costs about one check, and where `hit` is long (ispd18_test1's
    33-pin nets: 60-180 nets) the checks, one tree each, cost a hundred times more."""
    if crossing and len(hit) > 1:
        with limits(router, None if check_cap is None else RIPUP_CROSS_EFFORT * check_cap, router.max_windows):
            cross = crossing_blockers(router, f)
        if cross is not None and cross[0] and cross[0] != hit:
            yield tuple(cross[0]), cross[1]
    for j in nearest_first(router, f, could_free(router, f, hit)) if len(hit) > 1 else ():
        paths = router.paths[j]
        with router.components.trial() as mark:
            router._uncommit(j)
            router._release(f, True)
            try:
                with limits(router, check_cap, router.max_windows):
                    way, expanded, reason = router._grow_tree(router.design.nets[f], router.sites[f])
            finally:
                router._release(f, False)
            router.diagnose_expanded += expanded
            router._commit(paths)
            router._register(j, paths)
            mark.undo()
        if reason is None:
            yield (j,), way
    yield tuple(hit), router.ghost_paths[f][0]


def could_free(router: "Router", f: int, hit: list[int]) -> list[int]:
    """The nets of `hit` whose removal alone could let failed net f route, as far as the
    free space around the pin f's latest route could not reach (`Router.unreached`) tells:
    where that pin's free nodes and those joined to them (`floodk.pocket`, every move
    allowed either way, within POCKET_MARGIN of the pin) are closed in and miss some other
    pin of f, no route of f exists, and taking out a net changes that only if its copper
    frees a node or a move at the pocket: only a net with a path node within the halo's
    reach + 1 rows and columns and one layer of the pocket can. Otherwise (no pin known,
    the pocket open, or holding a node of every pin) all of `hit`. Order kept."""
    k = router.unreached.get(f)
    if k is None or len(hit) < 2:
        return list(hit)
    L, R, C = router.shape
    at = router.sites[f][k].nodes
    m = POCKET_MARGIN
    r0, r1 = max(int(at[:, 1].min()) - m, 0), min(int(at[:, 1].max()) + m + 1, R)
    c0, c1 = max(int(at[:, 2].min()) - m, 0), min(int(at[:, 2].max()) + m + 1, C)
    h, w = r1 - r0, c1 - c0
    rim = np.array([0 if r0 > 0 else -1, h - 1 if r1 < R else h, 0 if c0 > 0 else -1, w - 1 if c1 < C else w])
    seeds = (at[:, 0] * h + at[:, 1] - r0) * w + at[:, 2] - c0
    router._release(f, True)  # the grid as f's checks see it (with the nets of hit)
    try:
        srch = router.searcher
        seen, open_ = pocket(np.ascontiguousarray(~srch.blocked[:, r0:r1, c0:c1]),
                             np.ascontiguousarray(srch.forbidden[:, r0:r1, c0:c1]), seeds.astype(np.int64), rim)
    finally:
        router._release(f, False)
    if open_:
        return list(hit)
    for o, site in enumerate(router.sites[f]):
        n = site.nodes
        inside = (n[:, 1] >= r0) & (n[:, 1] < r1) & (n[:, 2] >= c0) & (n[:, 2] < c1)
        if o != k and not seen[n[inside, 0], n[inside, 1] - r0, n[inside, 2] - c0].any():
            break  # pin o is not in the pocket: f has no route now
    else:
        return list(hit)  # every pin in the pocket: its being closed proves nothing
    # a path node within one layer and `d` rows and columns of the pocket: by 2-D prefix
    # sums of the pocket grown by a layer up and down
    d = router.reach + 1
    near = seen.copy()
    near[1:] |= seen[:-1]
    near[:-1] |= seen[1:]
    acc = np.zeros((L, h + 1, w + 1), dtype=np.int64)
    acc[:, 1:, 1:] = near.cumsum(axis=1).cumsum(axis=2)
    keep = []
    for j in hit:
        cells = np.concatenate(router.paths[j])
        rows, cols = cells[:, 1], cells[:, 2]
        cells = cells[(rows >= r0 - d) & (rows < r1 + d) & (cols >= c0 - d) & (cols < c1 + d)]
        if not len(cells):
            continue
        ya, yb = np.clip(cells[:, 1] - r0 - d, 0, h), np.clip(cells[:, 1] - r0 + d + 1, 0, h)
        xa, xb = np.clip(cells[:, 2] - c0 - d, 0, w), np.clip(cells[:, 2] - c0 + d + 1, 0, w)
        ll = cells[:, 0]
        box = acc[ll, yb, xb] - acc[ll, ya, xb] - acc[ll, yb, xa] + acc[ll, ya, xa]
        if (box > 0).any():
            keep.append(j)
    return keep


def nearest_first(router: "Router", f: int, hit: list[int]) -> list[int]:
    """`hit` ordered by how near each net's wires come to the pin that f's latest route
    found no way to (`Router.unreached`; Chebyshev distance in grid steps to the pin's
    nodes' box, ties in the given order), or as given when that is not known: the net
    whose removal alone lets f route is most often one around it (ispd18_test1: 41 % fewer
    rip-up nodes, 644 M against 1.10 G, for the same 3150 nets routed)."""
    k = router.unreached.get(f)
    if k is None:
        return list(hit)
    at = router.sites[f][k].nodes[:, 1:]
    lo, hi = at.min(axis=0), at.max(axis=0)

    def gap(j: int) -> int:
        cells = np.concatenate(router.paths[j])[:, 1:]
        return int(np.maximum(np.maximum(lo - cells, cells - hi), 0).max(axis=1).min())

    return sorted(hit, key=gap)


def attempt(router: "Router", f: int, rip: list[int], rank: dict[int, int], early: bool = False,
            way: list[np.ndarray] | None = None) -> bool:
    """Rip up `rip`, route f, reroute them (in routing order); keep it (True) if more
    of these nets are routed than before, else put everything back exactly (False).
    More means all of them: with `early`, the reroutes stop at the first that fails.
    With `way` (a route of f that ripping `rip` clears), when that fails because a net
    of `rip` finds no way back (f took it), once more the other way round: `rip` rerouted
    while `way` holds f's place, then f routed."""
    with router.components.trial() as mark:
        return _attempt(router, f, rip, rank, early, way, mark)


def _attempt(router: "Router", f: int, rip: list[int], rank: dict[int, int], early: bool,
             way: list[np.ndarray] | None, mark: "_Mark") -> bool:
    saved = snapshot(router, [f] + rip)
    for j in rip:
        router._uncommit(j)
    if router.route_net(f).status == "routed":
        for j in rip:
            if router.route_net(j).status != "routed" and early:
                break
    if sum(router.paths[j] is not None for j in saved) > len(rip):
        return True
    # f routed, a ripped net did not (and the work limit, if any, is not used up)
    again = way is not None and router.paths[f] is not None and \
        (router.work_left is None or router.work_left > 1)
    restore(router, saved, rank)
    mark.undo()
    if not again:
        return False
    for j in rip:
        router._uncommit(j)
    router._commit(way)  # f's place held: its way is an obstacle to the reroutes
    router._register(f, way, [])  # (as copper only: no wide parts for their rule checks)
    for j in rip:
        if router.route_net(j).status != "routed" and early:
            break
    router._uncommit(f)
    if all(router.paths[j] is not None for j in rip) and router.route_net(f).status == "routed":
        return True
    restore(router, saved, rank)
    mark.undo()
    return False


def snapshot(router: "Router", nets: list[int]) -> dict:
    """What `restore` puts back of these nets: their paths, results, problem nodes and
    unreached pins."""
    return {j: (router.paths[j], router.results[j], router.problem_at.get(j), router.unreached.get(j))
            for j in nets}


def restore(router: "Router", saved: dict, rank: dict[int, int]) -> None:
    """Back to exactly the state of `snapshot`: the nets' current copper out (in routing
    order), their saved copper in."""
    touched = sorted(saved, key=rank.__getitem__)
    for j in touched:
        if router.paths[j] is not None:
            router._uncommit(j)
    for j in touched:
        paths, res, where, pin = saved[j]
        if paths is not None:
            router._commit(paths)
            router._register(j, paths)
        router.results[j] = res
        router.problem_at.pop(j, None)
        if where is not None:
            router.problem_at[j] = where
        router.unreached.pop(j, None)
        if pin is not None:
            router.unreached[j] = pin
