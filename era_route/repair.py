"""Rule repair: after rip-up, each routed net that the router left with rule problems it
knows of (merged-width spacing, `WideCopper.check`; a piece below minimum area that no stub
could grow, `era_route.minarea`) is routed again with the routed nets around those problems
ripped up, and an attempt is kept only when every net it touched routes again and their
problems add up to fewer than before; otherwise the grid and the results go back exactly.

A net's rule retries (`Router._route_tree`) search around what broke the rule, but the
copper of the nets routed before it stays where it is: a via stack walled in on its middle
layer, or a wire that must pass a wide pin where another net took the only other track,
cannot be mended from within. Here the neighbours make way: net i first, on a grid without
them, then each of them again (in routing order), as a detailed router's repair passes do.

The rip sets tried for net i, in order: none (the grid around i may have changed since it
was routed), each routed net with copper within REPAIR_RADIUS nodes of a problem node (the
nearest first, at most REPAIR_NEIGHBOURS), then all of those together. Each attempt expands
at most REPAIR_NET_EFFORT times the work of its nets' current routes and searches within
their windows (as rip-up's trials); the repair as a whole at most its budget. Passes repeat
while one keeps an attempt (at most REPAIR_PASSES): a net mended makes room that another's
attempt can use; a net is tried again only when it, or a net around it, was rerouted by an
attempt kept since its last try, or its neighbours changed. The count of problems only
falls, so nothing can cycle. A net's merged-width problems are counted against the nets
around it when it routes; one with a net that has since moved away would stay counted, so
the counts are taken again (`Router.recount`, which only lowers them) before the repair,
before each net's turn and after.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Callable

import numpy as np

from .result import RepairSummary
from .ripup import RIPUP_FLOOR, RIPUP_WINDOWS, limits, restore, snapshot

if TYPE_CHECKING:
    from .router import Router

REPAIR_RADIUS = 8  # nodes (Chebyshev, on the problem's layer): a neighbour's copper this close
REPAIR_NEIGHBOURS = 6  # the nearest neighbours ripped up, one at a time and then together
REPAIR_NET_EFFORT = 4.0  # an attempt: at most this many times its nets' current work
REPAIR_PASSES = 3  # passes over the nets with problems, while a pass keeps an attempt


def _work(router: "Router") -> int:
    return router.total_expanded + router.diagnose_expanded


def neighbours(router: "Router", i: int, rank: dict[int, int] | None = None) -> list[int]:
    """The routed nets (other than i) with path nodes within REPAIR_RADIUS of a node of net
    i's problems on the same layer, nearest first (then by `rank`, default routing order),
    at most REPAIR_NEIGHBOURS."""
    got = router.problem_at.get(i)
    if got is None or not len(got[0]):
        return []
    at = got[0]
    router._ensure_index()
    if rank is None:
        rank = {net: k for k, net in enumerate(router.order_idx)}
    mine = {lay: at[at[:, 0] == lay, 1:] for lay in np.unique(at[:, 0]).tolist()}
    found = []
    for j in router._nets_in(router._tiles_of([at], REPAIR_RADIUS)):
        if j == i or router.paths[j] is None:
            continue
        best = REPAIR_RADIUS + 1
        for path in router.paths[j]:
            for lay, nodes in mine.items():
                theirs = path[path[:, 0] == lay, 1:]
                if len(theirs):
                    best = min(best, int(np.abs(nodes[:, None, :] - theirs[None, :, :]).max(axis=2).min()))
        if best <= REPAIR_RADIUS:
            found.append((best, rank[j], j))
    return [j for _, _, j in sorted(found)[:REPAIR_NEIGHBOURS]]


def rip_sets(near: list[int]) -> list[tuple[int, ...]]:
    """The sets of neighbours to rip up, in the order to try them."""
    return [()] + [(j,) for j in near] + ([tuple(near)] if len(near) > 1 else [])


def _try(router: "Router", i: int, rip: tuple[int, ...], rank: dict[int, int]) -> bool:
    """Rip up net i and `rip`, route i, then `rip` in routing order; keep it (True) when
    every one of them routed and their problems add up to fewer, else put everything back
    exactly (False). Stops at the first net that fails."""
    with router.components.trial() as mark:
        nets = [i, *rip]
        before = sum(router.results[j].problems for j in nets)
        saved = snapshot(router, nets)
        for j in nets:
            router._uncommit(j)
        ok = True
        for j in [i, *sorted(rip, key=rank.__getitem__)]:
            if router.route_net(j).status != "routed":
                ok = False
                break
        if ok and sum(router.results[j].problems for j in nets) < before:
            for j in nets:  # what rip-up counted of them stays theirs
                router.results[j].ripped = saved[j][1].ripped
            return True
        restore(router, saved, rank)
        mark.undo()
        return False


def _recount(router: "Router") -> int:
    """Every net's rule problems counted again (`Router.recount`): their sum."""
    return sum(router.recount(i) for i in router.order_idx if router.results[i].problems)


def repair(router: "Router", budget: int | None = None,
           phase: Callable[[str, int, int], None] | None = None, passes: int = REPAIR_PASSES) -> RepairSummary:
    """At most `passes` passes over the routed nets with rule problems, in routing order
    (see the module doc), until a pass keeps nothing. `budget` caps the nodes it expands in
    all (None: no limit): no net is taken up once it is spent. `phase(label, done, total)`
    is told its progress."""
    rank = {net: k for k, net in enumerate(router.order_idx)}
    stats = RepairSummary(enabled=True, budget=budget or 0, stopped="done", problems_before=_recount(router))
    start = _work(router)
    kept_at: dict[int, int] = {}  # net -> the number of the last kept attempt that rerouted it
    tried: dict[int, tuple[int, list[int]]] = {}  # net -> (kept attempts then, its neighbours) at its last try
    while stats.passes < passes and stats.stopped == "done":
        todo = [i for i in router.order_idx if router.results[i].problems and router.recount(i)]
        if not todo:
            break
        stats.passes += 1
        stats.nets = stats.nets or len(todo)
        label = f"rule repair pass {stats.passes}: {len(todo)} net{'s' if len(todo) != 1 else ''} with rule problems"
        kept_any = False
        for k, i in enumerate(todo):
            if phase is not None:
                phase(label, k, len(todo))
            if budget is not None and _work(router) - start >= budget:
                stats.stopped = "budget"
                break
            if router.paths[i] is None or not router.results[i].problems or not router.recount(i):
                continue  # mended on the way by another net's repair
            near = neighbours(router, i, rank)
            last = tried.get(i)
            if last is not None and last[1] == near and all(kept_at.get(j, -1) < last[0] for j in [i, *near]):
                continue  # nothing around it moved since its last try: the same attempts again
            tried[i] = (stats.accepted, near)
            for rip in rip_sets(near):
                cap = int(REPAIR_NET_EFFORT * sum(max(router.results[j].expanded, RIPUP_FLOOR) for j in (i, *rip)))
                if budget is not None:
                    cap = min(cap, budget - (_work(router) - start))
                    if cap <= 1:  # spent
                        stats.stopped = "budget"
                        break
                stats.attempts += 1
                with limits(router, cap, RIPUP_WINDOWS):
                    kept = _try(router, i, rip, rank)
                if kept:
                    for j in (i, *rip):
                        kept_at[j] = stats.accepted
                    stats.accepted += 1
                    kept_any = True
                    break
            if stats.stopped == "budget":
                break
        if phase is not None:
            phase(label, len(todo), len(todo))
        if not kept_any:
            break
    stats.work = _work(router) - start
    stats.problems_after = _recount(router)
    return stats
