"""Rip-up that scales: the work limit every search obeys (`Router.work_left`), the windows a
rip-up search may take (`Router.max_windows`), each failed net's cap (`ripup.net_cap`), a
budget that is never overrun, and the per-net expansion distribution in the report.

Every routed result goes through the independent checker; the router's incremental grid
state after rip-up under tight limits is compared with one recomputed from scratch.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import era_route as er
from era_route import ripup as ripup_mod
from era_route.outputs import report_dict, write_all, write_report
from era_route.outputs.report import distribution
from era_route.router import WINDOW_MARGINS, Router

from test_bounded import _design as detour_design
from test_ripup import assert_clean, assert_state_exact, congested, corridor, routed, validate_routed_paths


# --------------------------------------------------------------------------- the search layer


@pytest.mark.nojit  # the kernel's cap, also in its plain-Python reading
def test_work_left_caps_every_search_exactly():
    d = detour_design(wall=False)
    router = Router(d)
    free = router._search(router.searcher, np.array([[0, 5, 5]]), np.array([0, 50, 150]))
    assert free.found and free.expanded > 50
    for cap in (0, 1, 2, 10, free.expanded - 1, free.expanded, free.expanded + 1, 10 * free.expanded):
        router.work_left = cap
        path = router._search(router.searcher, np.array([[0, 5, 5]]), np.array([0, 50, 150]))
        assert path.expanded <= cap  # never more than the limit ...
        assert router.work_left == cap - path.expanded >= 0  # ... and it is used up by what it took
        if cap > free.expanded:  # enough: the same search as without a limit
            assert path.found and np.array_equal(path.cells, free.cells) and path.expanded == free.expanded
        else:
            assert not path.found and path.status == "limit"
        if cap <= 1:
            assert path.expanded == 0  # used up: no query at all (a kernel cap of 0 is "no limit")
    router.work_left = None


def test_limits_nest_and_restore():
    router = Router(er.load_design(corridor()))
    assert (router.work_left, router.max_windows) == (None, None)
    with ripup_mod.limits(router, 100, 2):
        assert (router.work_left, router.max_windows) == (100, 2)
        with ripup_mod.limits(router, 500, 1):  # at most what the outer limit has left
            assert (router.work_left, router.max_windows) == (100, 1)
            router.work_left -= 30
        assert (router.work_left, router.max_windows) == (70, 2)  # the inner use counts outside
        with ripup_mod.limits(router, 20, 2):
            router.work_left -= 20
        assert router.work_left == 50
        with ripup_mod.limits(router, None, None):  # no limit of its own: the outer one's
            assert router.work_left == 50
            router.work_left -= 5
        assert router.work_left == 45
    assert (router.work_left, router.max_windows) == (None, None)


def test_max_windows_stops_before_the_whole_grid():
    """"far" goes round a wall's end 96 nodes away: found only on the whole grid (its third
    window covers the die), so with the searches held to the first two windows it fails."""
    d = detour_design(wall=True)
    router = routed(Router(d))
    far = next(i for i, n in enumerate(d.nets) if n.name == "far")
    assert router.results[far].status == "routed"
    router._uncommit(far)

    def grow(windows):
        before = list(router.window_searches)
        with ripup_mod.limits(router, None, windows):
            router._release(far, True)
            try:
                paths, _, reason = router._grow_tree(d.nets[far], router.sites[far])
            finally:
                router._release(far, False)
        return paths, reason, [a - b for a, b in zip(router.window_searches, before)]

    for windows in (1, 2):
        _, reason, ended = grow(windows)
        assert reason is not None and "no path" in reason and ended == [0] * len(ended)
    assert len(WINDOW_MARGINS) == 3
    for windows in (3, None):  # a window that takes the whole die is the whole grid
        paths, reason, ended = grow(windows)
        assert reason is None and paths and ended[-1] == 1 and min(int(p[:, 2].min()) for p in paths) < 4


# --------------------------------------------------------------------------- the budget


@pytest.mark.parametrize("seed,layers", [(3, 1), (5, 1), (11, 2), (12, 2)])
def test_work_never_exceeds_the_budget(seed, layers):
    design = er.load_design(congested(seed, layers))
    first = er.route(design, ripup=False)
    for effort in (0.001, 0.05, 0.3, 1.0, 3.0):
        on = er.route(design, ripup_effort=effort)
        rip = on.ripup
        assert rip.work <= rip.budget, (effort, rip)
        assert rip.budget == int(effort * max(sum(n.expanded for n in first.nets), 1000 * len(design.nets)))
        assert sum(rip.work_by_net.values()) <= rip.work
        assert len(on.failed) <= len(first.failed)
        assert rip.stopped in ("budget", "done", "passes")


def test_without_net_limits_the_budget_is_overrun():
    """The behaviour the per-net limits fix: with none, one failed net's trials run between
    two budget checks and can overrun it; with them, never."""
    overruns = 0
    for seed, layers in [(3, 1), (5, 1), (11, 2), (12, 2)]:
        design = er.load_design(congested(seed, layers))
        for effort in (0.05, 0.3):
            old = er.route(design, ripup_effort=effort, ripup_net_effort=None)
            new = er.route(design, ripup_effort=effort)
            overruns += old.ripup.work > old.ripup.budget
            assert new.ripup.work <= new.ripup.budget
    assert overruns


@pytest.mark.parametrize("seed,layers", [(3, 1), (11, 2), (12, 2)])
def test_tight_limits_leave_an_exact_grid(tmp_path, seed, layers):
    """Caps that cut searches short inside attempts: every attempt is still undone (or kept)
    exactly, and every routed path is legal."""
    design = er.load_design(congested(seed, layers))
    for net_effort in (0.0, 0.05, 0.5):
        router = routed(Router(design))
        stats = router.ripup(3, budget=10**9, net_effort=net_effort)
        assert (router.work_left, router.max_windows, router.penalty) == (None, None, None)  # limits put back
        assert_state_exact(router)
        validate_routed_paths(router)
        assert stats.net_effort == net_effort
        if net_effort == 0.0 and stats.work_by_net:
            assert stats.capped == len(stats.work_by_net) and stats.accepted == 0
    result = er.route(design, ripup_net_effort=0.05)
    assert_clean(design, result, tmp_path)


def test_net_cap_counts_the_nets_involved():
    design = er.load_design(congested(11, 2))
    router = routed(Router(design))
    failed = [i for i in router.order_idx if router.results[i].status == "failed"]
    router.wire_free_routes(failed)
    f = next(i for i in failed if router.explain(i))
    hit = router.explain(f)
    own = max(router.results[f].expanded, 1000)
    others = sum(max(router.results[j].expanded, 1000) for j in hit)
    assert ripup_mod.net_cap(router, f, hit, 2.5) == int(2.5 * ((len(hit) + 1) * own + others))
    assert ripup_mod.net_cap(router, f, hit, 0) == 0


def test_per_net_limits_keep_completion_here():
    """On the small congested designs, the default per-net limits route as many nets as
    unlimited trials do (and never more work than the budget)."""
    for seed, layers in [(3, 1), (5, 1), (11, 2), (12, 2)]:
        design = er.load_design(congested(seed, layers))
        new, old = er.route(design), er.route(design, ripup_net_effort=None)
        assert len(new.failed) <= len(old.failed), seed
        assert new.ripup.work <= new.ripup.budget


# --------------------------------------------------------------------------- the report


def reference_distribution(values: dict[str, int]) -> dict:
    v = np.array(sorted(values.values()), dtype=np.int64)
    if not len(v):
        return {"nets": 0, "total": 0, "p50": 0, "p90": 0, "p99": 0, "max": 0, "max_net": None}
    pct = {f"p{q}": int(np.percentile(v, q, method="inverted_cdf")) for q in (50, 90, 99)}
    top = int(v.max())
    return {"nets": len(v), "total": int(v.sum()), **pct, "max": top,
            "max_net": sorted(k for k, x in values.items() if x == top)[0]}


@pytest.mark.parametrize("n", [0, 1, 2, 3, 7, 10, 99, 100, 101, 250])
def test_distribution_is_nearest_rank(n):
    rng = np.random.default_rng(n)
    values = {f"n{k:03d}": int(x) for k, x in enumerate(rng.integers(0, 50, n))}
    assert distribution(values) == reference_distribution(values)


def test_report_says_where_the_work_went():
    design = er.load_design(congested(11, 2))
    result = er.route(design)
    rep = report_dict(result)
    exp = rep["expansions"]
    assert list(exp) == ["first_pass", "ripup", "proved_apart"]
    assert exp.pop("proved_apart") == {"connections": result.proved_apart[0], "labellings": result.proved_apart[1]}
    first = er.route(design, ripup=False)
    # the first pass's distribution is that of the first run's nets, whatever rip-up rerouted
    assert exp["first_pass"] == reference_distribution({n.name: n.expanded for n in first.nets})
    assert exp["first_pass"]["total"] == sum(n.expanded for n in first.nets)
    by_net = exp["ripup"].pop("by_net")
    capped = exp["ripup"].pop("capped")
    assert by_net == dict(sorted(result.ripup.work_by_net.items())) and by_net
    assert exp["ripup"] == reference_distribution(by_net)
    assert capped == result.ripup.capped
    assert rep["ripup"]["work"] <= rep["ripup"]["budget"] and rep["ripup"]["net_effort"] == 4.0
    assert set(by_net) <= {n.name for n in design.nets}
    off = report_dict(first)
    assert off["ripup"]["net_effort"] is None and off["expansions"]["ripup"]["nets"] == 0


def test_summary_prints_the_distribution():
    from io import StringIO

    from rich.console import Console

    result = er.route(er.load_design(congested(11, 2)))
    buf = StringIO()
    er.outputs.print_summary(result, Console(file=buf, width=300))
    text = buf.getvalue()
    d = report_dict(result)["expansions"]
    assert f"Expanded per net, first pass: p50 {d['first_pass']['p50']}, p90 {d['first_pass']['p90']}" in text
    assert f"Expanded per net, rip-up: p50 {d['ripup']['p50']}" in text
    assert f"of a budget of {result.ripup.budget}" in text


def test_rerun_is_byte_identical(tmp_path):
    raw = congested(12, layers=2)
    outs = []
    for k in range(2):
        result = er.route(er.load_design(json.loads(json.dumps(raw))), ripup_effort=0.5)
        assert result.ripup.attempts
        d = tmp_path / str(k)
        files = write_all(result, d, ["gds", "def"])
        files["json"] = write_report(result, d / "r.json")
        outs.append({fmt: p.read_bytes() for fmt, p in files.items()})
    assert outs[0] == outs[1]


def test_route_rejects_a_bad_net_effort():
    design = er.load_design(corridor())
    for bad in (-1, float("nan"), float("inf"), True, "4"):
        with pytest.raises(ValueError, match="ripup_net_effort"):
            er.route(design, ripup_net_effort=bad)


def test_cli_ripup_net_effort(tmp_path):
    from typer.testing import CliRunner

    from era_route.cli import app

    src = tmp_path / "corridor.json"
    src.write_text(json.dumps(corridor()))

    def run(out, *args):
        return CliRunner().invoke(app, ["route", str(src), "-q", "--formats", "json", "-o", str(tmp_path / out),
                                        *map(str, args)])

    for out, value, want in (("a", 2.5, 2.5), ("b", 0, None)):
        ok = run(out, "--ripup-net-effort", value)
        assert ok.exit_code == 0, ok.output
        rep = json.loads((tmp_path / out / "corridor.report.json").read_text())
        assert rep["ripup"]["net_effort"] == want and rep["totals"]["failed"] == 0
    for value in (-1, "nan", "inf"):
        bad = run("bad", "--ripup-net-effort", value)
        assert bad.exit_code == 2 and "--ripup-net-effort" in bad.output and not (tmp_path / "bad").exists()
