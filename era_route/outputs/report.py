"""The routing report: a JSON-ready dict, a JSON file, and a terminal summary (rich).

`report_dict(result)` gives, in this key order::

    design, units ("um"), algorithm, order, seed (of order "random", else null), cleanup,
    totals:  nets, routed, failed, length_um, vias, expanded, rule_problems
    ripup:   enabled, passes, attempts, accepted, ripped {net: times}, expanded, budget, work,
             stopped (off, done, passes, budget, time), net_effort
    repair:  enabled, passes, nets, attempts, accepted, problems_before, problems_after, budget, work,
             stopped (off, done, budget), via_shapes {vias, problems_before, problems_after}
    failed:  [{name, reason, blocked_by}]
    expansions: first_pass {nets, total, p50, p90, p99, max, max_net},
             ripup {nets, total, p50, p90, p99, max, max_net, capped, by_net {net: nodes}}
    nets:    [{name, pins, status, reason, blocked_by, ripped, length_um, vias, bends45,
               bends90, lower_bound_um, ratio, expanded, problems}]   (in routing order)

`blocked_by` lists the routed nets in a failed net's way (empty: no path at all, or a pin
that cannot reach the grid; the reason says which); `ripup.expanded` counts the nodes
expanded by failure diagnosis and by rip-up and rule-repair work that did not end up in a
kept route.
`problems` (and `rule_problems`, their sum) count the rule problems the router knows it left
in a routed net's copper (merged-width spacing, a piece below minimum area); `repair` says
what rule repair (`era_route.repair`) did about them, and `repair.via_shapes` how many grid vias
then took another shape of their via to clear one (`era_route.viashape`, with or without
repair; the problems before and after). The checker's report is the verdict:
these are the router's own count, which can differ from it.
`expansions` says where the work went: the distribution over nets (nearest-rank
percentiles) of the nodes each net's first-pass route expanded, and of the nodes rip-up's
trials expanded for each failed net it took up (`by_net`; `capped`: the nets whose trials
stopped at their own limit, `net_effort` times the work of the nets involved).

Floats are rounded with `round(x, 6)` (and -0.0 becomes 0.0), so the report of a design is
byte-identical from run to run. Wall-clock times are measurements, not results, and differ
between runs: they go to a file of their own (`timings_dict`, `write_timings`: per-net
`time_s` and the phases load, rasterise, route, write), and `report_dict(result,
timings=True)` puts them back into one dict for callers who want everything together.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table
from rich.text import Text

from ..result import RoutingResult
from .atomic import atomic_write

__all__ = ["distribution", "report_dict", "report_json", "write_report", "timings_dict", "write_timings",
           "format_table", "print_summary"]


def _f(v: float | None) -> float | None:
    if v is None:
        return None
    v = float(v)
    if not math.isfinite(v):
        return None
    r = round(v, 6)
    return 0.0 if r == 0 else r


def distribution(values: dict[str, int]) -> dict[str, Any]:
    """{nets, total, p50, p90, p99, max, max_net} of per-net node counts: nearest-rank
    percentiles (a value some net has), max_net the first by name of those at the max."""
    v = sorted(values.values())
    n = len(v)

    def pct(q: int) -> int:
        return v[max(math.ceil(q * n / 100) - 1, 0)] if n else 0

    top = max(v) if n else 0
    return {"nets": n, "total": sum(v), "p50": pct(50), "p90": pct(90), "p99": pct(99), "max": top,
            "max_net": min((k for k, x in values.items() if x == top), default=None)}


def report_dict(result: RoutingResult, timings: bool = False) -> dict[str, Any]:
    """The report as plain dicts/lists/str/int/float; `timings=False` omits wall-clock times."""
    nets = []
    for n in result.nets:
        entry: dict[str, Any] = {
            "name": n.name,
            "pins": n.pins,
            "status": n.status,
            "reason": n.reason,
            "blocked_by": list(n.blocked_by),
            "ripped": n.ripped,
            "length_um": _f(n.length),
            "vias": len(n.vias),
            "bends45": n.bends45,
            "bends90": n.bends90,
            "lower_bound_um": _f(n.lower_bound),
            "ratio": _f(n.ratio),
            "expanded": n.expanded,
            "problems": n.problems,
        }
        if timings:
            entry["time_s"] = _f(n.time_s)
        nets.append(entry)
    failed = result.failed
    rip, rep = result.ripup, result.repair
    totals: dict[str, Any] = {
        "nets": len(result.nets),
        "routed": len(result.nets) - len(failed),
        "failed": len(failed),
        "length_um": _f(result.total_length),
        "vias": result.total_vias,
        "expanded": sum(n.expanded for n in result.nets),
        "rule_problems": sum(n.problems for n in result.nets),
    }
    if timings:
        totals["time_s"] = _f(sum(n.time_s for n in result.nets))
    out: dict[str, Any] = {
        "design": result.design.name,
        "units": "um",
        "algorithm": result.algorithm,
        "order": result.order,
        "seed": result.seed,
        "cleanup": result.cleanup,
        "totals": totals,
        "ripup": {
            "enabled": rip.enabled,
            "passes": rip.passes,
            "attempts": rip.attempts,
            "accepted": rip.accepted,
            "ripped": dict(sorted(rip.ripped.items())),
            "expanded": rip.expanded,
            "budget": rip.budget,
            "work": rip.work,
            "stopped": rip.stopped,
            "net_effort": _f(rip.net_effort),
        },
        "repair": {
            "enabled": rep.enabled,
            "passes": rep.passes,
            "nets": rep.nets,
            "attempts": rep.attempts,
            "accepted": rep.accepted,
            "problems_before": rep.problems_before,
            "problems_after": rep.problems_after,
            "budget": rep.budget,
            "work": rep.work,
            "stopped": rep.stopped,
            "via_shapes": {"vias": rep.vias_reshaped, "problems_before": rep.problems_routed,
                           "problems_after": rep.problems_final},
        },
        "failed": [{"name": n.name, "reason": n.reason, "blocked_by": list(n.blocked_by)} for n in failed],
    }
    first = result.first_pass_expanded or [n.expanded for n in result.nets]
    out["expansions"] = {
        "first_pass": distribution({n.name: e for n, e in zip(result.nets, first)}),
        "ripup": {**distribution(rip.work_by_net), "capped": rip.capped,
                  "by_net": dict(sorted(rip.work_by_net.items()))},
        "proved_apart": {"connections": result.proved_apart[0], "labellings": result.proved_apart[1]},
    }
    if result.corridor_searches is not None:  # routed with guides
        out["guides"] = {"from": "global route" if result.guides is not None else "file",
                         "found_in_corridor": result.corridor_searches[0],
                         "searched_beyond": result.corridor_searches[1]}
    if timings:
        out["timings"] = {k: _f(v) for k, v in result.timings.items()}
        out["route_phases"] = {k: _f(v) for k, v in result.route_phases.items()}
    out["nets"] = nets
    return out


def report_json(result: RoutingResult, timings: bool = False) -> str:
    return json.dumps(report_dict(result, timings=timings), indent=2, ensure_ascii=False) + "\n"


def write_report(result: RoutingResult, path: str | os.PathLike[str], timings: bool = False) -> Path:
    """Write the JSON report (indent 2, fixed key order, trailing newline) atomically."""
    return atomic_write(path, report_json(result, timings=timings))


def timings_dict(result: RoutingResult) -> dict[str, Any]:
    """Wall-clock times: {design, phases: {phase: s}, route_phases: {part: s}, total_s,
    nets: {name: s}}; route_phases splits the phase "route" (first pass, rip-up, repair,
    diagnosis), so total_s is the sum of phases alone."""
    return {
        "design": result.design.name,
        "phases": {k: _f(v) for k, v in result.timings.items()},
        "route_phases": {k: _f(v) for k, v in result.route_phases.items()},
        "total_s": _f(sum(result.timings.values())),
        "nets": {n.name: _f(n.time_s) for n in result.nets},
    }


def write_timings(result: RoutingResult, path: str | os.PathLike[str]) -> Path:
    """Write `timings_dict` as JSON atomically (differs between runs, unlike the report)."""
    return atomic_write(path, json.dumps(timings_dict(result), indent=2, ensure_ascii=False) + "\n")


def _fmt(v: float | None, nd: int = 3) -> str:
    return "-" if v is None else f"{v:.{nd}f}"


def format_table(result: RoutingResult, limit: int = 50) -> Table:
    """Per-net table of the first `limit` nets, with a "... N more" row when truncated."""
    t = Table(title=f"{result.design.name}: {result.algorithm}, order {result.order}")
    for col, just in (
        ("net", "left"), ("pins", "right"), ("status", "left"), ("length um", "right"),
        ("ratio", "right"), ("vias", "right"), ("bends 45/90", "right"),
        ("expanded", "right"), ("time s", "right"),
    ):
        t.add_column(col, justify=just)  # type: ignore[arg-type]
    for n in result.nets[:limit]:
        status = "[green]routed[/]" if n.status == "routed" else f"[red]{n.status}[/]"
        t.add_row(
            Text(n.name), str(n.pins), status, _fmt(n.length), _fmt(n.ratio), str(len(n.vias)),
            f"{n.bends45}/{n.bends90}", str(n.expanded), _fmt(n.time_s, 4),
        )
    if len(result.nets) > limit:
        t.add_row(f"... {len(result.nets) - limit} more", *[""] * 8)
    return t


_STOPPED = {"done": "nothing left to try", "passes": "the pass limit (--ripup-passes)",
            "budget": "its work limit (--ripup-effort times the first pass)", "time": "the time limit"}


def print_summary(result: RoutingResult, console: Console | None = None, limit: int = 50) -> None:
    """Print the per-net table, totals, failed nets with reasons and the time split."""
    console = console or Console()
    console.print(format_table(result, limit=limit))
    r = report_dict(result)
    tot = r["totals"]
    console.print(
        f"[bold]Totals:[/] {tot['routed']}/{tot['nets']} nets routed, {tot['failed']} failed, "
        f"length {tot['length_um']:.3f} um, {tot['vias']} vias, {tot['expanded']} nodes expanded"
    )
    rip = r["ripup"]
    if rip["enabled"] and rip["attempts"]:
        ripped = ", ".join(f"{k} x{v}" for k, v in list(rip["ripped"].items())[:limit])
        if len(rip["ripped"]) > limit:
            ripped += f", ... {len(rip['ripped']) - limit} more"
        why = _STOPPED.get(rip["stopped"], rip["stopped"])
        budget = f" of a budget of {rip['budget']}" if rip["budget"] else ""
        console.print(f"[bold]Rip-up:[/] {rip['passes']} pass(es), {rip['attempts']} attempt(s), "
                      f"{rip['accepted']} kept, {rip['work']} nodes expanded{budget}; stopped: {why}; "
                      f"ripped: {ripped or 'none'}", highlight=False)
    rep = r["repair"]
    if rep["enabled"] and rep["nets"]:
        console.print(f"[bold]Rule repair:[/] {rep['nets']} net(s) with rule problems, {rep['passes']} pass(es), "
                      f"{rep['attempts']} attempt(s), {rep['accepted']} kept; problems {rep['problems_before']} -> "
                      f"{rep['problems_after']}, {rep['work']} nodes expanded of a budget of {rep['budget']}"
                      + ("; stopped at its budget" if rep["stopped"] == "budget" else ""), highlight=False)
    for label, d in (("first pass", r["expansions"]["first_pass"]), ("rip-up", r["expansions"]["ripup"])):
        if d["nets"]:
            console.print(Text.assemble(
                (f"Expanded per net, {label}:", "bold"),
                f" p50 {d['p50']}, p90 {d['p90']}, p99 {d['p99']}, max {d['max']} ({d['max_net']}), "
                f"over {d['nets']} nets, {d['total']} in all"
                + (f", {d['capped']} stopped at their limit" if d.get("capped") else "")), highlight=False)
    if r["failed"]:
        console.print(f"[bold red]Failed nets ({len(r['failed'])}):[/]")
        for f in r["failed"][:limit]:
            console.print(f"  {f['name']}: {f['reason'] or 'no reason given'}", markup=False, highlight=False)
        if len(r["failed"]) > limit:
            console.print(f"  ... {len(r['failed']) - limit} more")
    if result.timings:
        total = sum(result.timings.values())
        parts = ", ".join(f"{k} {v:.3f} s" for k, v in result.timings.items())
        console.print(f"[bold]Time:[/] {parts} (total {total:.3f} s)")
        if result.route_phases:
            parts = ", ".join(f"{k} {v:.3f} s" for k, v in result.route_phases.items())
            console.print(f"  route: {parts}", highlight=False)
