"""Rip-up and reroute: passes over the failed nets, ripping up the routed nets in each one's
way and keeping an attempt only when more nets end up routed (see `ripup`). Part of the
router: it works on the `Router`'s grid and results through its commit / uncommit.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Callable

from .diagnose import explain, wire_free_routes
from .result import RipupSummary

if TYPE_CHECKING:
    from .router import Router


def _work(router: "Router") -> int:
    return router.total_expanded + router.diagnose_expanded


def ripup(router: "Router", passes: int, deadline: float | None = None, budget: int | None = None,
          phase: Callable[[str, int, int], None] | None = None) -> RipupSummary:
    """Rip-up and reroute: passes over the failed nets, in routing order.

    For a failed net f, the routed nets in its way (`explain`) are ripped up (first each
    one alone whose removal lets f route, then all together, see `_rip_sets`); f is
    routed, then they are rerouted in routing order. An attempt is kept only if more of
    these nets are routed than before; otherwise the grid and the results go back
    exactly as they were. So the number of routed nets only grows and nothing can cycle;
    an attempt (f, the same nets ripped) is never tried twice; a pass that keeps no
    attempt ends the loop.

    `budget` caps the nodes expanded by rip-up as a whole (diagnosis, checks and
    attempts): no new failed net is taken up once it is spent (stopped "budget"), so the
    run ends in work proportional to the budget, and deterministically (unlike `deadline`).
    `phase(label, done, total)` is told each pass's progress over its failed nets.
    """
    stats = RipupSummary(enabled=True, budget=budget or 0)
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
        wire_free_routes(router, failed)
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
            hit = explain(router, f)
            if not hit:
                continue
            for rip in rip_sets(router, f, hit):
                if (f, rip) in tried:
                    continue
                if budget is not None and _work(router) - start >= budget:
                    break  # the check before the next net says so
                tried.add((f, rip))
                stats.attempts += 1
                for j in rip:
                    ripped[j] += 1
                if attempt(router, f, list(rip), rank):
                    stats.accepted += 1
                    kept = True
                    break
        if phase is not None:
            phase(label, len(failed), len(failed))
        if stopped is None and not kept:
            stopped = "done"
    stats.stopped = stopped
    stats.work = _work(router) - start
    stats.ripped = {nets[j].name: ripped[j] for j in sorted(range(len(nets)), key=lambda j: nets[j].name)
                    if ripped[j]}
    for j, r in enumerate(router.results):
        r.ripped = ripped[j]
    return stats

def rip_sets(router: "Router", f: int, hit: list[int]):
    """The sets of routed nets to rip up for failed net f, in the order to try them:
    each single net of `hit` whose removal alone lets f route (checked by a search on
    the grid without that net's wires), then all of `hit` together."""
    for j in hit if len(hit) > 1 else ():
        paths = router.paths[j]
        router._uncommit(j)
        router._release(f, True)
        try:
            _, expanded, reason = router._grow_tree(router.design.nets[f], router.sites[f])
        finally:
            router._release(f, False)
        router.diagnose_expanded += expanded
        router._commit(paths)
        router._register(j, paths)
        if reason is None:
            yield (j,)
    yield tuple(hit)

def attempt(router: "Router", f: int, rip: list[int], rank: dict[int, int]) -> bool:
    """Rip up `rip`, route f, reroute them (in routing order); keep it (True) if more
    of these nets are routed than before, else put everything back exactly (False)."""
    saved = {j: (router.paths[j], router.results[j]) for j in [f] + rip}
    for j in rip:
        router._uncommit(j)
    if router.route_net(f).status == "routed":
        for j in rip:
            router.route_net(j)
    if sum(router.paths[j] is not None for j in saved) > len(rip):
        return True
    touched = sorted(saved, key=rank.__getitem__)
    for j in touched:  # undo: back to exactly the state before the attempt
        if router.paths[j] is not None:
            router._uncommit(j)
    for j in touched:
        paths, res = saved[j]
        if paths is not None:
            router._commit(paths)
            router._register(j, paths)
        router.results[j] = res
    return False
