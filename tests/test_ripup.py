"""Rip-up and reroute, failure reasons and the net orders "constrained" and "random".

Every routed result goes through the independent checker (`check_gds`) and the grid-level
validation of test_route; the grid paths of routed nets are validated with
`validate.validate_path` on the grid each net saw; the router's incremental grid state
(stamp / unstamp) is compared with one computed from scratch with the numpy reference
`raster.path_halo`.
"""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import era_route as er
from era_route import diagnose
from era_route import ripup as ripup_mod
from era_route.outputs import report_dict, write_all, write_report
from era_route.raster import path_halo
from era_route.router import Router, net_order

from designgen import designs as random_designs
from designgen import random_design
from test_route import assert_consistent, base, check, grid_problems, ring
from validate import validate_path

ROOT = Path(__file__).resolve().parent.parent


# --------------------------------------------------------------------------- designs


def corridor(detour: bool = True) -> dict:
    """A wall across the whole die with a one-track gap; net b (long) must pass the gap,
    net a (short, so routed first) runs straight across the gap's mouth. With `detour`,
    a can go round b's left pin instead; without, b's pin is at the die edge and there is
    no room for both."""
    d = base("corridor", die=(0, 0, 30, 20))
    d["obstacles"] = [{"rect": [14, -1, 16, 9.9]}, {"rect": [14, 11.1, 16, 21]}]
    left = [3.5, 10.5] if detour else [0.5, 10.5]
    d["nets"] = [
        {"name": "a", "pins": [{"at": [12.5, 6.5]}, {"at": [12.5, 14.5]}]},
        {"name": "b", "pins": [{"at": left}, {"at": [27.5, 10.5]}]},
    ]
    return d


def enclosed() -> dict:
    """Net "boxed" has a pin inside a closed ring of obstacles: no path at all."""
    d = corridor()
    d["obstacles"] += ring(20, 2, 27, 8)
    d["nets"].append({"name": "boxed", "pins": [{"at": [23.5, 5.5]}, {"at": [2.5, 2.5]}]})
    return d


def congested(seed: int, layers: int = 1) -> dict:
    """Many nets on little room (the benchmark's family, small)."""
    return random_design(seed, size=(14, 18), layers=(layers, layers), max_obstacles=3, max_nets=14,
                         pins=(2, 3), obstacle_clearance=1.0, net_separation=1.6, name=f"cong{seed}")


def by_name(result) -> dict:
    return {n.name: n for n in result.nets}


def routed(router: Router) -> Router:
    """The router after its first pass: every net routed once, in routing order."""
    for i in router.order_idx:
        router.route_net(i)
    return router


def assert_clean(design, result, directory: Path) -> None:
    """Consistent, passes the independent checker (failed nets allowed) and the grid check."""
    assert_consistent(design, result)
    _, report = check(design, result, directory)
    assert report.ok, report.summary()
    assert grid_problems(design, result) == []


# --------------------------------------------------------------------------- grid state


def scratch_state(router: Router) -> tuple[np.ndarray, np.ndarray]:
    """(hard blocked, hard forbidden) recomputed from the design alone plus the halos of the
    nets routed now, with the numpy reference `path_halo` (not the Numba stamp)."""
    hb = router.base_blocked.copy()
    hf = router.base_forb.copy().reshape(-1)
    for paths in router.paths:
        for p in paths or []:
            h = path_halo(p, router.stencils, router.shape)
            hb.reshape(-1)[h.nodes] = True
            np.bitwise_or.at(hf, h.move_index, (np.uint16(1) << h.move_k.astype(np.uint16)).astype(np.uint16))
    return hb, hf.reshape(router.shape)


def assert_state_exact(router: Router) -> None:
    hb, hf = scratch_state(router)
    assert np.array_equal(router.hard_blocked, hb)
    assert np.array_equal(router.hard_forb, hf)
    # no net's pins are released now: the searcher sees hard | every pin reservation
    assert np.array_equal(router.searcher.blocked, hb | (router._owner != 0))
    assert np.array_equal(router.searcher.forbidden, hf | router._pin_forb)


def validate_routed_paths(router: Router) -> int:
    """Validate every routed net's grid paths on the grid that net sees (the others' wires
    and pins, not its own): take it out, release its pins, check, put it back. Returns the
    number of paths checked."""
    count = 0
    for i, paths in enumerate(router.paths):
        if paths is None:
            continue
        router._uncommit(i)
        router._release(i, True)
        blocked, forb = router.searcher.blocked.copy(), router.searcher.forbidden.copy()
        router._release(i, False)
        router._commit(paths)
        router._register(i, paths)
        for p in paths:
            validate_path(blocked, p, p[0], p[-1], forbidden=forb, via_cost=router.design.rules.via_cost)
            count += 1
    return count


# --------------------------------------------------------------------------- rip-up


def test_ripup_routes_what_sequential_routing_cannot(tmp_path):
    design = er.load_design(corridor())
    seq = er.route(design, ripup=False)
    nets = by_name(seq)
    assert nets["a"].status == "routed" and nets["b"].status == "failed"
    assert nets["b"].blocked_by == ["a"]
    assert nets["b"].reason.startswith("blocked by already-routed net a ")
    assert seq.ripup.enabled is False and seq.ripup.attempts == 0
    assert_clean(design, seq, tmp_path / "seq")

    rip = er.route(design)  # rip-up is on by default
    assert not rip.failed, [(n.name, n.reason) for n in rip.failed]
    assert (rip.ripup.enabled, rip.ripup.passes, rip.ripup.attempts, rip.ripup.accepted) == (True, 1, 1, 1)
    assert rip.ripup.ripped == {"a": 1} and rip.ripup.stopped == "done"
    nets = by_name(rip)
    assert nets["a"].ripped == 1 and nets["b"].ripped == 0
    # a made room: it now goes round b's left pin, longer than its straight first route
    assert nets["a"].length > by_name(seq)["a"].length + 10
    assert_clean(design, rip, tmp_path / "rip")
    rep = report_dict(rip)
    assert rep["ripup"] == {"enabled": True, "passes": 1, "attempts": 1, "accepted": 1, "ripped": {"a": 1},
                            "expanded": rip.ripup.expanded, "budget": rip.ripup.budget,
                            "work": rip.ripup.work, "stopped": "done", "net_effort": 4.0}
    assert rip.ripup.expanded > 0
    # the default budget: RIPUP_EFFORT times the first pass's nodes (at least RIPUP_FLOOR a net)
    first = sum(n.expanded for n in seq.nets)
    assert rip.ripup.budget == int(er.router.RIPUP_EFFORT * max(first, er.router.RIPUP_FLOOR * 2))
    assert 0 < rip.ripup.work < rip.ripup.budget  # it finished ("done") inside the budget
    # no budget left: rip-up stops before its first attempt, and says why
    phases = []
    none = er.route(design, ripup_effort=0, phase=lambda label, done, total: phases.append((label, done, total)))
    assert [n.name for n in none.failed] == ["b"]
    assert (none.ripup.attempts, none.ripup.stopped, none.ripup.budget) == (0, "budget", 0)
    assert phases[0] == ("rasterising", 0, 0)
    assert ("rip-up pass 1: 1 failed net", 0, 1) in phases and ("diagnosis: 1 failed net", 1, 1) in phases
    assert [e["ripped"] for e in rep["nets"]] == [1, 0]


def test_router_paths_are_valid_after_ripup():
    router = Router(er.load_design(corridor()))
    for i in router.order_idx:
        router.route_net(i)
    assert router.results[1].status == "failed"
    stats = router.ripup(3)
    assert stats.accepted == 1 and all(r.status == "routed" for r in router.results)
    assert_state_exact(router)
    assert validate_routed_paths(router) == 2
    assert_state_exact(router)


def test_failed_attempt_is_undone_exactly(tmp_path):
    """No room for both: the attempt routes b but not a, so it is undone; the result is the
    sequential one, and b says which net is in its way."""
    design = er.load_design(corridor(detour=False))
    seq = er.route(design, ripup=False)
    rip = er.route(design)
    assert [n.name for n in rip.failed] == ["b"]
    assert (rip.ripup.attempts, rip.ripup.accepted, rip.ripup.ripped) == (1, 0, {"a": 1})
    assert by_name(rip)["b"].blocked_by == ["a"]
    assert [(n.name, n.status, n.wires, n.vias, n.reason) for n in rip.nets] == \
        [(n.name, n.status, n.wires, n.vias, n.reason) for n in seq.nets]
    assert_clean(design, rip, tmp_path)
    router = routed(Router(design))
    router.ripup(3)
    assert_state_exact(router)


def test_failure_reasons(tmp_path):
    design = er.load_design(enclosed())
    for ripup in (False, True):
        result = er.route(design, ripup=ripup)
        nets = by_name(result)
        boxed = nets["boxed"]
        assert boxed.status == "failed" and boxed.blocked_by == []
        assert boxed.reason.startswith("no path at all, even with the other nets' wires ignored")
        assert "nets[2].pins" in boxed.reason
        if ripup:
            assert nets["b"].status == "routed"  # rip-up gets b through, and nothing for boxed
        else:
            assert nets["b"].blocked_by == ["a"]
        rep = report_dict(result)
        assert {f["name"]: f["blocked_by"] for f in rep["failed"]} == \
            ({"boxed": []} if ripup else {"b": ["a"], "boxed": []})
        assert_clean(design, result, tmp_path / str(ripup))


def test_pin_without_grid_access_is_no_path_at_all():
    d = corridor()
    # a block with a small hole that holds the pin but no grid node
    d["obstacles"] += [{"rect": [20, 14, 22.9, 19]}, {"rect": [23.5, 14, 26, 19]},
                       {"rect": [22.9, 14, 23.5, 16.3]}, {"rect": [22.9, 16.9, 23.5, 19]}]
    d["nets"].append({"name": "buried", "pins": [{"at": [23.2, 16.6]}, {"at": [2.5, 17.5]}]})
    result = er.route(er.load_design(d))
    buried = by_name(result)["buried"]
    assert buried.status == "failed" and buried.blocked_by == []
    assert buried.reason.startswith("no path at all: pin nets[2].pins[0]")


def test_ripup_limits_and_options():
    design = er.load_design(corridor())
    none = er.route(design, ripup_passes=0)
    assert none.ripup.enabled and none.ripup.passes == 0 and none.ripup.stopped == "passes"
    assert [n.name for n in none.failed] == ["b"]
    timed = er.route(design, ripup_time_s=0.0)  # the deadline has passed before the first attempt
    assert timed.ripup.stopped == "time" and timed.ripup.attempts == 0
    for kwargs, word in [({"ripup_passes": -1}, "ripup_passes"), ({"ripup_passes": True}, "ripup_passes"),
                         ({"ripup_passes": 1.5}, "ripup_passes"), ({"ripup_time_s": math.nan}, "ripup_time_s"),
                         ({"ripup_time_s": -1}, "ripup_time_s"), ({"seed": "7"}, "seed"),
                         ({"seed": True}, "seed")]:
        with pytest.raises(ValueError, match=word):
            er.route(design, **kwargs)


@pytest.mark.parametrize("name", ["tiny", "board2", "dense"])
def test_ripup_changes_nothing_when_every_net_routes(name):
    design = er.load_design(ROOT / "designs" / f"{name}.json")
    off = er.route(design, ripup=False)
    on = er.route(design)
    assert not on.failed and not off.failed
    assert (on.ripup.attempts, on.ripup.passes, on.ripup.stopped) == (0, 0, "done")
    a, b = report_dict(off), report_dict(on)
    assert a.pop("ripup")["enabled"] is False and b.pop("ripup")["enabled"] is True
    assert a.pop("repair")["enabled"] is False
    rep = b.pop("repair")  # no rule problems either: rule repair has nothing to take up
    assert rep["enabled"] is True and (rep["passes"], rep["nets"], rep["attempts"], rep["work"]) == (0, 0, 0, 0)
    assert a == b


def test_rerun_with_ripup_is_byte_identical(tmp_path):
    raws = [corridor(), congested(3), congested(11, layers=2)]
    assert any(er.route(er.load_design(r)).ripup.attempts for r in raws[1:])  # rip-up did work here
    for raw in raws:
        outs = []
        for k in range(2):
            result = er.route(er.load_design(json.loads(json.dumps(raw))))
            d = tmp_path / f"{raw['name']}{k}"
            files = write_all(result, d, ["gds", "def", "svg"])
            files["json"] = write_report(result, d / "r.json")
            outs.append({fmt: p.read_bytes() for fmt, p in files.items()})
        for fmt in outs[0]:
            assert outs[0][fmt] == outs[1][fmt], (raw["name"], fmt)


@pytest.mark.parametrize("seed,layers", [(3, 1), (5, 1), (11, 2), (12, 2)])
def test_congested_designs_check_clean(tmp_path, seed, layers):
    design = er.load_design(congested(seed, layers))
    off = er.route(design, ripup=False)
    on = er.route(design)
    assert len(on.failed) <= len(off.failed)  # attempts are kept only when they route more
    for result, sub in ((off, "off"), (on, "on")):
        assert_clean(design, result, tmp_path / sub)
        for n in result.failed:
            assert n.reason.startswith(("no path at all", "blocked by already-routed net")), n.reason
            assert all(b in {m.name for m in result.nets if m.status == "routed"} for b in n.blocked_by)
    router = routed(Router(design))
    router.ripup(3)
    assert_state_exact(router)
    validate_routed_paths(router)


def reference_blockers(router: Router, paths: list[np.ndarray], exclude: int) -> list[int]:
    """Routed nets whose `path_halo` holds a node of `paths` or a move along them (brute force)."""
    L, R, C = router.shape
    nodes = np.concatenate([p[:, 0] * R * C + p[:, 1] * C + p[:, 2] for p in paths])
    steps = []
    for p in paths:
        for a, b in zip(p[:-1], p[1:]):
            d = tuple(int(v) for v in b - a)
            k = {(1, 0, 0): 8, (-1, 0, 0): 9}.get(d)
            if k is None:
                k = [tuple(x) for x in er.grid.DIRS.tolist()].index(d[1:])
            steps.append(int(a[0] * R * C + a[1] * C + a[2]) * 16 + k)
            steps.append(int(b[0] * R * C + b[1] * C + b[2]) * 16 + er.grid.opposite(k))
    out = []
    for j in router.order_idx:
        if j == exclude or router.paths[j] is None:
            continue
        for q in router.paths[j]:
            h = path_halo(q, router.stencils, router.shape)
            if np.isin(nodes, h.nodes).any() or np.isin(steps, h.move_index * 16 + h.move_k).any():
                out.append(j)
                break
    return out


@pytest.mark.parametrize("seed,layers", [(3, 1), (14, 1), (11, 2), (12, 1)])
def test_blockers_match_brute_force(seed, layers):
    router = Router(er.load_design(congested(seed, layers)))
    for i in router.order_idx:
        router.route_net(i)
    checked = 0
    for i in router.order_idx:
        if router.results[i].status == "failed":
            router.wire_free_routes([i])
            ghost, _ = router.ghost_paths[i]
            if ghost is None:
                continue
            # the wire-free tree avoids obstacles and the other nets' pins (not their wires)
            own = router._owner
            free_grid = router.base_blocked | ((own != 0) & (own != i + 1))
            for p in ghost:
                validate_path(free_grid, p, p[0], p[-1])
            got = router.blockers(ghost, exclude=i)
            assert got == reference_blockers(router, ghost, i) and got
            checked += 1
    assert checked
    assert_state_exact(router)


def crowded(seed: int, layers: int) -> dict:
    """More nets on a larger die than `congested`: failed nets whose wire-free route crosses
    many routed nets, where a route that crosses few of them exists."""
    return random_design(seed, size=(24, 24), layers=(layers, layers), max_obstacles=4, max_nets=30,
                         pins=(2, 3), obstacle_clearance=1.0, net_separation=1.6, name=f"crowd{seed}")


def penalised_cost(router: Router, paths: list[np.ndarray], penalty: np.ndarray) -> float:
    """What the weighted search prices `paths` at: their length and vias (validate_path's
    recount) plus `penalty` at every node entered."""
    total = 0.0
    for p in paths:
        total += validate_path(np.zeros(router.shape, dtype=bool), p, p[0], p[-1],
                               via_cost=router.design.rules.via_cost).cost
        total += float(penalty[p[1:, 0], p[1:, 1], p[1:, 2]].sum())
    return total


@pytest.mark.parametrize("seed,layers", [(4, 1), (12, 1), (14, 2)])
def test_crossing_blockers(seed, layers):
    """The route that may cross wires at a price: legal on the grid without wires, its
    blockers those of the brute force, and for two-pin nets never dearer (at that price)
    than the shortest wire-free route, so it crosses no more wire; it crosses fewer nets
    than that route on these designs."""
    router = routed(Router(er.load_design(crowded(seed, layers))))
    penalty = diagnose.wire_penalty(router)
    crossable = (router.hard_blocked & ~router.base_blocked) | (router.hard_forb != router.base_forb)
    assert np.array_equal(penalty, np.where(crossable, diagnose.CROSS_PENALTY, 0))
    checked, fewer = 0, 0
    for i in router.order_idx:
        if router.results[i].status != "failed":
            continue
        hit = router.explain(i)
        got = diagnose.crossing_blockers(router, i)  # no window limit here: the whole grid
        if not hit or got is None:
            continue
        nets, paths = got
        own = router._owner
        free_grid = router.base_blocked | ((own != 0) & (own != i + 1))
        for p in paths:
            validate_path(free_grid, p, p[0], p[-1])
        assert nets == reference_blockers(router, paths, i)
        if len(router.design.nets[i].pins) == 2:
            ghost = router.ghost_paths[i][0]
            assert penalised_cost(router, paths, penalty) <= penalised_cost(router, ghost, penalty) + 1e-9
        checked += 1
        fewer += len(nets) < len(hit)
    assert checked and fewer
    assert_state_exact(router)  # the searches switched the grid and back


def _without_new_rip_sets(monkeypatch) -> None:
    """Rip-up as before the fewest-crossings sets and the held ways."""
    sets, att = ripup_mod.rip_sets, ripup_mod.attempt
    monkeypatch.setattr(ripup_mod, "rip_sets", lambda r, f, hit, cap=None, crossing=True: sets(r, f, hit, cap, False))
    monkeypatch.setattr(ripup_mod, "attempt", lambda r, f, rip, rank, early=False, way=None: att(r, f, rip, rank, early))


@pytest.mark.parametrize("seed,layers,gain", [(4, 1, 2), (12, 1, 1), (26, 1, 1), (26, 2, 1)])
def test_fewest_crossings_and_held_ways_route_more(tmp_path, monkeypatch, seed, layers, gain):
    """On these designs rip-up routes `gain` more nets with the fewest-crossings rip set
    (seeds 4, 12) and the other way round, f's way held while the ripped nets reroute
    (seed 26), than without them; the result checks clean and the grid state is exact."""
    design = er.load_design(crowded(seed, layers))
    on = er.route(design)
    with monkeypatch.context() as m:
        _without_new_rip_sets(m)
        off = er.route(design)
    assert len(on.failed) + gain <= len(off.failed)
    assert_clean(design, on, tmp_path)
    router = routed(Router(design))
    router.ripup(3)
    assert_state_exact(router)
    assert validate_routed_paths(router)


def whole_state(router: Router) -> tuple:
    """Everything an attempt may change: the grids, each net's paths and result (the same
    objects), the rule-problem nodes, the wide copper, the tile index and the pins failed
    nets could not reach."""
    return (router.hard_blocked.copy(), router.hard_forb.copy(), router.searcher.blocked.copy(),
            router.searcher.forbidden.copy(), [None if p is None else [q.copy() for q in p] for p in router.paths],
            list(router.results), {i: (w.copy(), n) for i, (w, n) in router.problem_at.items()},
            sorted(router.wide._paths), {t: set(v) for t, v in router._tile_nets.items() if v},
            dict(router.unreached))


def same_state(a: tuple, b: tuple) -> bool:
    arrays = all(np.array_equal(x, y) for x, y in zip(a[:4], b[:4]))
    paths = all((p is None) == (q is None) and (p is None or all(np.array_equal(u, v) for u, v in zip(p, q)))
                for p, q in zip(a[4], b[4]))
    results = all(x is y for x, y in zip(a[5], b[5]))
    problems = a[6].keys() == b[6].keys() and all(np.array_equal(a[6][k][0], b[6][k][0]) and a[6][k][1] == b[6][k][1]
                                                   for k in a[6])
    return arrays and paths and results and problems and a[7:] == b[7:]


def test_rejected_attempts_in_both_orders_are_undone_exactly(monkeypatch):
    """Every attempt rip-up rejects, also one tried the other way round (f's way held
    while the ripped nets reroute), leaves the router exactly as it found it."""
    design = er.load_design(crowded(26, 1))
    router = routed(Router(design))
    router._ensure_index()
    att, restore = ripup_mod.attempt, ripup_mod.restore
    undone = {"attempts": 0, "twice": 0, "restores": 0}

    def counted(*args, **kw):
        undone["restores"] += 1
        return restore(*args, **kw)

    def checked(r, f, rip, rank, early=False, way=None):
        before = whole_state(r)
        undone["restores"] = 0
        kept = att(r, f, rip, rank, early, way)
        if not kept:
            assert same_state(before, whole_state(r)), (f, rip)
            undone["attempts"] += 1
            undone["twice"] += undone["restores"] == 2
        return kept

    monkeypatch.setattr(ripup_mod, "restore", counted)
    monkeypatch.setattr(ripup_mod, "attempt", checked)
    router.ripup(3)
    assert undone["attempts"] and undone["twice"]
    assert_state_exact(router)


# --------------------------------------------------------------------------- stamp / unstamp


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_designs(size=(12, 24), max_nets=8, net_separation=2.0), st.randoms(use_true_random=False))
def test_unstamp_equals_restamp_from_scratch(raw, rnd):
    """Routing, removing and re-adding nets in any order leaves the grid exactly as if the
    nets routed now had been stamped onto the bare design."""
    router = Router(er.load_design(raw))
    for i in router.order_idx:
        router.route_net(i)
    assert_state_exact(router)
    routed = [i for i, p in enumerate(router.paths) if p is not None]
    removed = []
    for i in rnd.sample(routed, len(routed)):
        if rnd.random() < 0.7:
            removed.append((i, router.paths[i]))
            router._uncommit(i)
            assert_state_exact(router)
        if removed and rnd.random() < 0.3:  # put one back
            j, paths = removed.pop(rnd.randrange(len(removed)))
            router._commit(paths)
            router._register(j, paths)
            assert_state_exact(router)


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_designs(size=(80, 140), max_nets=10, pins=(2, 5), per_layer=True, eol=True),
       st.randoms(use_true_random=False))
def test_unstamp_on_a_die_of_many_tiles_equals_restamp_from_scratch(raw, rnd):
    """On a die of several tiles each way, taking a net out stamps again only the parts of
    the other nets' paths whose halos reach into its tiles; the grid still equals the
    routed nets stamped onto the bare design."""
    router = Router(er.load_design(raw))
    _, R, C = router.shape
    assert min(R, C) > 2 * router.tile
    for i in router.order_idx:
        router.route_net(i)
    routed = [i for i, p in enumerate(router.paths) if p is not None]
    for i in rnd.sample(routed, len(routed)):
        paths = router.paths[i]
        router._uncommit(i)
        assert_state_exact(router)
        if rnd.random() < 0.5:
            router._commit(paths)
            router._register(i, paths)
            assert_state_exact(router)


# --------------------------------------------------------------------------- orders


def test_random_order_is_seeded(tmp_path):
    design = er.load_design(ROOT / "designs" / "dense.json")
    n = len(design.nets)
    orders = {s: net_order(design, "random", seed=s) for s in (0, 1, 2)}
    for s, o in orders.items():
        assert sorted(o) == list(range(n)) and o == net_order(design, "random", seed=s)
    assert len({tuple(o) for o in orders.values()}) == 3
    assert net_order(design, "random") == orders[0]  # seed None = 0
    r1 = er.route(design, order="random", seed=2)
    assert [x.name for x in r1.nets] == [design.nets[i].name for i in orders[2]]
    assert r1.order == "random" and r1.seed == 2 and report_dict(r1)["seed"] == 2
    r2 = er.route(design, order="random", seed=2)
    assert report_dict(r1) == report_dict(r2)
    assert er.route(design).seed is None
    assert_clean(design, r1, tmp_path)


def constrained_design() -> dict:
    """Net "tight" has a pin in a narrow pocket; "roomy" and "middle" have open pins."""
    d = base("constrained", die=(0, 0, 30, 20))
    d["obstacles"] = [{"rect": [1, 2, 2.9, 8]}, {"rect": [4.1, 2, 6, 8]}, {"rect": [1, 1, 6, 2.9]},
                      {"rect": [11, 1, 13, 9]}]
    d["nets"] = [
        {"name": "roomy", "pins": [{"at": [20.5, 15.5]}, {"at": [26.5, 15.5]}]},
        {"name": "tight", "pins": [{"at": [3.5, 3.5]}, {"at": [10.5, 14.5]}]},
        {"name": "middle", "pins": [{"at": [9.5, 4.5]}, {"rect": [16, 3, 17, 4]}, {"at": [20.5, 8.5]}]},
    ]
    return d


def test_constrained_order(tmp_path):
    design = er.load_design(constrained_design())
    router = Router(design, order="constrained")
    free = [router._free_around(i) for i in range(3)]
    # counted directly: nodes within 3 of the pin's node not blocked by obstacles or other pins
    for i, (lo, total) in enumerate(free):
        counts = []
        for site in router.sites[i]:
            (r0, c0), (r1, c1) = site.nodes[:, 1:].min(axis=0), site.nodes[:, 1:].max(axis=0)
            n = 0
            for r in range(max(r0 - 3, 0), min(r1 + 4, router.shape[1])):
                for c in range(max(c0 - 3, 0), min(c1 + 4, router.shape[2])):
                    own = router._owner[0, r, c]
                    n += (not router.base_blocked[0, r, c]) and own in (0, i + 1)
            counts.append(n)
        assert (lo, total) == (min(counts), sum(counts))
    assert free[1][0] < free[2][0] < free[0][0], free
    assert [design.nets[i].name for i in router.order_idx] == ["tight", "middle", "roomy"]
    result = er.route(design, order="constrained")
    assert [n.name for n in result.nets] == ["tight", "middle", "roomy"] and result.order == "constrained"
    assert not result.failed
    assert_clean(design, result, tmp_path)
    with pytest.raises(ValueError, match="constrained"):
        net_order(design, "constrained")


@pytest.mark.parametrize("order", er.ORDERS)
def test_every_order_on_a_congested_design(tmp_path, order):
    design = er.load_design(congested(5, layers=2))
    result = er.route(design, order=order, seed=4)
    assert sorted(n.name for n in result.nets) == sorted(n.name for n in design.nets)
    assert result.order == order
    assert_clean(design, result, tmp_path)


# --------------------------------------------------------------------------- command line


def test_cli_ripup_and_order_options(tmp_path):
    from typer.testing import CliRunner

    from era_route.cli import app

    src = tmp_path / "corridor.json"
    src.write_text(json.dumps(corridor()))

    def run(*args):
        return CliRunner().invoke(app, ["route", str(src), "-q", "--formats", "json,gds", *map(str, args)])

    off = run("-o", tmp_path / "off", "--no-ripup", "--check")
    assert off.exit_code == 1, off.output
    rep = json.loads((tmp_path / "off" / "corridor.report.json").read_text())
    assert rep["failed"][0]["blocked_by"] == ["a"] and rep["ripup"]["enabled"] is False
    on = run("-o", tmp_path / "on", "--check")
    assert on.exit_code == 0, on.output
    rep = json.loads((tmp_path / "on" / "corridor.report.json").read_text())
    assert rep["totals"]["failed"] == 0 and rep["ripup"]["ripped"] == {"a": 1}
    none = run("-o", tmp_path / "none", "--ripup-passes", 0)
    assert none.exit_code == 1
    rnd = run("-o", tmp_path / "rnd", "--order", "random", "--seed", 5)
    rep = json.loads((tmp_path / "rnd" / "corridor.report.json").read_text())
    assert rnd.exit_code == 0 and rep["order"] == "random" and rep["seed"] == 5
    bad = run("-o", tmp_path / "bad", "--ripup-passes", -1)
    assert bad.exit_code == 2 and "--ripup-passes" in bad.output and not (tmp_path / "bad").exists()


# --------------------------------------------------------------------------- clean-up


def test_cleanup_option(tmp_path):
    """route(cleanup=...) runs era_route.cleanup on every found path before it is committed:
    a lone net is never longer with it, the results stay legal, and the report says so."""
    raw = random_design(5, size=(30, 40), max_obstacles=40, layers=(1, 1), obstacle_clearance=0.8)
    raw["nets"] = raw["nets"][:1]  # one net among many obstacles: nothing else changes
    lone = er.load_design(raw)
    off, on = er.route(lone, cleanup=False), er.route(lone)
    assert (off.cleanup, on.cleanup) == (False, True) and report_dict(on)["cleanup"] is True
    assert on.total_length < off.total_length - 1e-6  # ERA*'s detours, straightened
    design = er.load_design(ROOT / "designs" / "dense.json")
    results = [er.route(design, cleanup=c) for c in (False, True)]
    assert report_dict(results[0]) != report_dict(results[1])
    for k, (d, r) in enumerate([(lone, off), (lone, on), (design, results[0]), (design, results[1])]):
        assert_clean(d, r, tmp_path / str(k))


def test_unreached_pin_and_nearest_first():
    """A failed net's result keeps the pin its route found no way to (`Router.unreached`),
    and the single-blocker checks take the blockers nearest to that pin first, by the
    Chebyshev distance from their wires to the box of the pin's nodes."""
    design = er.load_design(crowded(26, 1))
    router = routed(Router(design))
    failed = [i for i in router.order_idx if router.results[i].status != "routed"]
    assert failed and set(router.unreached) <= set(failed)
    checked = []
    for f in failed:
        if f not in router.unreached:
            continue
        k = router.unreached[f]
        pin = router.sites[f][k]
        assert pin.pin.path in router.results[f].reason
        hit = router.explain(f)
        if not hit or len(hit) < 2:
            continue
        order = ripup_mod.nearest_first(router, f, hit)
        assert sorted(order) == sorted(hit)
        rows, cols = pin.nodes[:, 1], pin.nodes[:, 2]

        def brute(j):  # cell by cell: steps to the pin nodes' box
            return min(max(max(rows.min() - r, r - rows.max(), 0), max(cols.min() - c, c - cols.max(), 0))
                       for p in router.paths[j] for _, r, c in p.tolist())

        gaps = [brute(j) for j in order]
        assert gaps == sorted(gaps)
        checked.append((f, len(hit), gaps[0], gaps[-1]))
    assert any(lo < hi for _, _, lo, hi in checked)  # the order did something
    for f in failed:  # a new route renews what it could not reach, or forgets it once routed
        res = router.route_net(f)
        if res.status == "routed":
            assert f not in router.unreached
        elif f in router.unreached:
            assert router.sites[f][router.unreached[f]].pin.path in res.reason


COULD_FREE_CASES = [(26, 1), (4, 1), (12, 1), (14, 2), (3, 1), (11, 2)]


@pytest.mark.parametrize("seed,layers", COULD_FREE_CASES)
def test_could_free_keeps_every_single_blocker_that_helps(seed, layers):
    """`could_free` drops only nets whose removal alone does not let the failed net route:
    every net of `hit` whose single check (`rip_sets`'s search without its wires) routes
    the failed net is kept, and the grid is exactly as before."""
    _check_could_free(seed, layers)


def _check_could_free(seed: int, layers: int) -> int:
    """The test above on one design; returns how many nets `could_free` dropped."""
    design = er.load_design(crowded(seed, 1) if layers == 1 and seed in (26, 4, 12) else congested(seed, layers))
    router = routed(Router(design))
    failed = [i for i in router.order_idx if router.results[i].status != "routed"]
    dropped = 0
    for f in failed:
        hit = router.explain(f)
        if len(hit) < 2:
            continue
        keep = ripup_mod.could_free(router, f, hit)
        assert [j for j in hit if j in keep] == keep  # a subsequence: order kept
        helps = []
        for j in hit:
            paths = router.paths[j]
            router._uncommit(j)
            router._release(f, True)
            try:
                _, _, reason = router._grow_tree(design.nets[f], router.sites[f])
            finally:
                router._release(f, False)
            router._commit(paths)
            router._register(j, paths)
            if reason is None:
                helps.append(j)
        assert set(helps) <= set(keep), (design.name, f, helps, keep)
        dropped += len(hit) - len(keep)
    assert_state_exact(router)
    return dropped


def test_could_free_drops_nets():
    """On these designs the pocket test does drop nets (the test above is not vacuous)."""
    assert sum(_check_could_free(s, l) for s, l in COULD_FREE_CASES) > 0
