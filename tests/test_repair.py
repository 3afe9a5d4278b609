"""Rule repair (`era_route.repair`): a routed net left with a rule problem is routed again with
the routed nets around the problem ripped up; an attempt is kept only when every net routes
and the problems fall, and otherwise everything goes back exactly."""

from __future__ import annotations

import numpy as np
from rich.console import Console

import era_route as er
from era_route import repair
from era_route.outputs.report import report_json
from era_route.router import Router
from test_minarea import _WALLS, _checks
from test_route import assert_consistent, grid_problems

_EAST_OPEN = [r for r in _WALLS if r != [5.6, 4.9, 7.5, 5.6]]  # M2 walls: the stack's east side open


def _walled_stack(with_wall_net: bool = True):
    """Net n: a via stack at (5.25, 5.25), M1 and M3 walled in around it, so its M2 piece
    (two pads) can grow to M2's AREA only by a stub east, out of the channel that M2's walls
    leave (to x = 7.5) and on. Net a, routed first ("file" order), runs straight up M2 at
    x = 8.25 across that way out, where its wire leaves n's stub no room."""
    layers = [{"name": "M1", "gds": [10, 0]},
              {"name": "M2", "gds": [20, 0], "direction": "horizontal", "min_area": 1.0},
              {"name": "M3", "gds": [30, 0]}]
    obstacles = [{"rect": r, "layer": lay} for r in _WALLS for lay in ("M1", "M3")]
    obstacles += [{"rect": r, "layer": "M2"} for r in _EAST_OPEN]
    nets = [{"name": "n", "pins": [{"at": [5.25, 5.25], "layer": "M1"}, {"at": [5.25, 5.25], "layer": "M3"}]}]
    if with_wall_net:
        nets.insert(0, {"name": "a", "pins": [{"at": [8.25, 1.25], "layer": "M2"},
                                              {"at": [8.25, 10.25], "layer": "M2"}]})
    return er.load_design({
        "name": "walled", "die": [0, 0, 20, 20], "grid": {"pitch": 0.5},
        "rules": {"wire_width": 0.2, "spacing": 0.2, "via_cost": 1.0}, "layers": layers,
        "vias": [{"name": "V1", "gds": [15, 0], "size": 0.2}, {"name": "V2", "gds": [25, 0], "size": 0.2}],
        "obstacles": obstacles, "nets": nets,
    })


def _first_pass(d) -> Router:
    router = Router(d, order="file")
    for i in router.order_idx:
        router.route_net(i)
    return router


def test_the_stack_alone_grows_its_stub_east():
    (n,) = er.route(_walled_stack(False), order="file").nets
    assert n.status == "routed" and n.problems == 0
    (stub,) = n.wires
    assert stub.layer == "M2" and stub.points[0] == (5.25, 5.25) and stub.points[-1][0] > 8.25


def test_the_wall_net_leaves_the_stack_short_and_the_router_knows():
    router = _first_pass(_walled_stack())
    a, n = router.results
    assert a.status == "routed" and n.status == "routed"
    assert n.wires == [] and len(n.vias) == 2 and n.problems == 1 and a.problems == 0
    where, shorts = router.problem_at[1]
    assert tuple(where[0]) == (1, 10, 10) and shorts == 1  # the stack's M2 node: a short piece
    assert router.recount(1) == 1 and router.results[1].problems == 1  # still walled in
    assert repair.neighbours(router, 1) == [0]  # a's wire, 6 nodes east of the stack
    router.problem_at[1] = (np.array([[1, 10, 2]], dtype=np.int64), 1)  # far west of a: 14 nodes
    assert repair.neighbours(router, 1) == []


def test_repair_rips_up_the_wall_net_and_both_come_back_clean(tmp_path):
    d = _walled_stack()
    result = er.route(d, order="file")
    a, n = result.nets
    assert a.status == "routed" and n.status == "routed"
    assert n.problems == 0 and a.problems == 0 and a.ripped == n.ripped == 0
    (stub,) = n.wires
    assert stub.layer == "M2" and stub.points[-1][0] > 8.25  # east, past where a ran
    assert a.length > 9.0  # a goes round the stub's end now
    rep = result.repair
    assert (rep.nets, rep.problems_before, rep.problems_after, rep.accepted) == (1, 1, 0, 1)
    assert rep.stopped == "done" and 0 < rep.work <= rep.budget
    assert_consistent(d, result)
    assert grid_problems(d, result) == []
    for report in _checks(d, result, tmp_path):
        assert report.ok, report.summary()
    off = er.route(d, order="file", ripup=False)  # no repair without rip-up: the checker sees it
    assert off.repair.enabled is False and off.nets[1].problems == 1
    for report in _checks(d, off, tmp_path / "off"):
        assert [(v.net, v.layer) for v in report.min_area] == [("n", "M2")]


def test_report_carries_the_problems_and_the_repair():
    result = er.route(_walled_stack(), order="file")
    rep = er.report_dict(result)
    assert rep["totals"]["rule_problems"] == 0
    assert rep["repair"]["problems_before"] == 1 and rep["repair"]["problems_after"] == 0
    assert rep["repair"]["passes"] == 1  # the pass that mended n; none is left to run
    assert [n["problems"] for n in rep["nets"]] == [0, 0]
    console = Console(record=True, width=200)
    er.print_summary(result, console)
    text = console.export_text()
    assert "Rule repair: 1 net(s) with rule problems, 1 pass(es), " in text and "problems 1 -> 0" in text


def _state(router: Router):
    s = router.searcher
    return (s.blocked.copy(), s.forbidden.copy(), router.hard_blocked.copy(), router.hard_forb.copy(),
            [None if p is None else [q.copy() for q in p] for p in router.paths],
            list(router.results), {k: (v[0].copy(), v[1]) for k, v in router.problem_at.items()})


def _same(x, y) -> bool:
    for u, v in zip(x[:4], y[:4]):
        if not np.array_equal(u, v):
            return False
    if len(x[4]) != len(y[4]) or any((p is None) != (q is None) for p, q in zip(x[4], y[4])):
        return False
    for p, q in zip(x[4], y[4]):
        if p is not None and (len(p) != len(q) or not all(np.array_equal(a, b) for a, b in zip(p, q))):
            return False
    return all(a is b for a, b in zip(x[5], y[5])) and x[6].keys() == y[6].keys() \
        and all(np.array_equal(x[6][k][0], y[6][k][0]) and x[6][k][1] == y[6][k][1] for k in x[6])


def test_an_attempt_that_does_not_lower_the_problems_is_undone_exactly():
    router = _first_pass(_walled_stack())
    rank = {net: k for k, net in enumerate(router.order_idx)}
    before = _state(router)
    assert repair._try(router, 1, (), rank) is False  # n alone again: the same short stack
    assert _same(before, _state(router))
    # a rip set that routes but does not lower the count is undone too: a's problems are 0
    assert repair._try(router, 0, (), rank) is False
    assert _same(before, _state(router))
    assert router.wide._paths.keys() == {0, 1} and all(router.wide._paths[j][0] is router.paths[j] for j in (0, 1))


def test_recount_drops_what_is_no_longer_there_and_never_raises():
    router = _first_pass(_walled_stack())
    router.results[1].problems = 3  # a stale count: its one short piece is all there is now
    assert router.recount(1) == 1 and router.results[1].problems == 1
    # net a, as if counted with a merged-width problem against copper that has since moved
    router.results[0].problems, router.problem_at[0] = 1, (np.array([[1, 10, 16]], dtype=np.int64), 0)
    assert router.recount(0) == 0 and router.results[0].problems == 0 and 0 not in router.problem_at
    assert router.recount(0) == 0  # a net without problems stays at none


def test_rip_sets_order():
    assert repair.rip_sets([]) == [()]
    assert repair.rip_sets([4]) == [(), (4,)]
    assert repair.rip_sets([4, 2]) == [(), (4,), (2,), (4, 2)]


def test_a_spent_budget_stops_the_repair_and_says_so():
    router = _first_pass(_walled_stack())
    stats = repair.repair(router, budget=1)
    assert (stats.stopped, stats.attempts, stats.accepted, stats.work) == ("budget", 0, 0, 0)
    assert stats.problems_before == stats.problems_after == 1 and router.results[1].problems == 1
    router = _first_pass(_walled_stack())
    router.results[0].ripped, router.results[1].ripped = 2, 1  # as rip-up would have counted them
    enough = repair.repair(router, budget=None)  # no limit: it mends n
    assert (enough.stopped, enough.accepted, enough.problems_after) == ("done", 1, 0)
    assert [r.ripped for r in router.results] == [2, 1]  # the rerouted nets keep rip-up's counts


def test_a_repaired_design_is_byte_identical_from_run_to_run(tmp_path):
    outs = []
    for k in range(2):
        result = er.route(_walled_stack(), order="file")
        assert result.repair.accepted == 1
        files = er.write_all(result, tmp_path / str(k), ["gds", "def", "svg"])
        outs.append({fmt: p.read_bytes() for fmt, p in files.items()} | {"report": report_json(result).encode()})
    assert outs[0] == outs[1]
