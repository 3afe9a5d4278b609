"""ERA* + path clean-up against exact A*, on the queries of bench_search.py (same maps,
same seed, same pairs), in one run.

    PYTHONPATH=. python benchmarks/bench_cleanup.py [--quick] [--out docs/bench]

For every query: ERA* (Searcher.find), A* (the reference length), then `cleanup_cells` on
ERA*'s path in several configurations (the default straightening, one pass only, and the
optional corridor A* of radius 1 and 2 after it), and `find(cleanup=True)` (timed in
turn with the plain `find()`, so both see the same cache state). Each timed call is
repeated `--repeat` times and the minimum kept (the machine is shared). Every
cleaned path is checked (contiguous 8-moves, free cells, no corner cut, same end nodes,
never longer than ERA*'s, never shorter than A*'s).

Reported per category: total length over A* (sum of lengths / sum of A* lengths - 1), %
optimal (within 1e-6 of A*), and clean-up time as % of ERA*'s search time (median of the
per-query ratios, and ratio of the totals). Writes <out>/cleanup_table.md and
<out>/cleanup_results.json.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import gc
import json
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE))
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

import bench_search as B  # noqa: E402
import era_route  # noqa: E402
from era_route import Searcher  # noqa: E402
from era_route.cleanup import cleanup_cells  # noqa: E402

OPT_TOL = 1e-6
# CPU time of this thread: on the shared machine another process's time slices do not land
# in a measurement (cache interference still can); --wall uses time.perf_counter instead
CLOCK = time.thread_time
# name -> cleanup_cells options
CONFIGS = {
    "default": dict(),
    "1 pass": dict(passes=1),
    "+tube r1": dict(radius=1),
    "+tube r2": dict(radius=2),
}


def timed(fn, repeat):
    best = math.inf
    for _ in range(repeat):
        t0 = CLOCK()
        out = fn()
        best = min(best, CLOCK() - t0)
    return out, best


def run_map(m, repeat):
    blocked = m["blocked"]
    s = Searcher(blocked, corner_cutting=False)
    recs = []
    gc.collect()
    gc.disable()
    try:
        for i, (a, b, _ref) in enumerate(m["pairs"]):
            # find() and find(cleanup=True) alternate, so both see the same cache state
            t_era = t_fc = math.inf
            for _ in range(repeat):
                t0 = CLOCK()
                era = s.find(a, b)
                t1 = CLOCK()
                fc = s.find(a, b, cleanup=True)
                t2 = CLOCK()
                t_era, t_fc = min(t_era, t1 - t0), min(t_fc, t2 - t1)
            ast = s.find(a, b, algorithm="astar")
            rec = dict(category=m["category"], map=m["name"], pair=i, era_len=era.length, era_t=t_era,
                       astar_len=ast.length, era_exp=era.expanded, n=len(era.cells))
            for name, opts in CONFIGS.items():
                cells, t = timed(lambda: cleanup_cells(era.cells, s, **opts), repeat)
                chk = B.check_path(cells, blocked, a, b)
                assert chk["ok"] and chk["cuts"] == 0, (m["name"], i, name, chk)
                assert ast.length - 1e-9 <= chk["length"] <= era.length + 1e-9, (m["name"], i, name, chk)
                rec[name] = dict(len=chk["length"], t=t)
                if name == "default":
                    cells0 = cells
            assert abs(fc.length - rec["default"]["len"]) < 1e-9 and np.array_equal(fc.cells, cells0)
            rec["find_cleanup_t"] = t_fc
            recs.append(rec)
    finally:
        gc.enable()
    return recs


def _med(x):
    return statistics.median(x) if x else float("nan")


def summarize(recs):
    a = sum(r["astar_len"] for r in recs)
    e = sum(r["era_len"] for r in recs)
    te = [r["era_t"] for r in recs]
    out = dict(queries=len(recs), astar_len=a, era_len=e, era_over=100 * (e / a - 1),
               era_opt=100 * sum(abs(r["era_len"] - r["astar_len"]) < OPT_TOL for r in recs) / len(recs),
               era_t_sum=sum(te), era_t_med=_med(te))
    for name in CONFIGS:
        ln = sum(r[name]["len"] for r in recs)
        tc = [r[name]["t"] for r in recs]
        out[name] = dict(len=ln, over=100 * (ln / a - 1),
                         opt=100 * sum(abs(r[name]["len"] - r["astar_len"]) < OPT_TOL for r in recs) / len(recs),
                         t_sum=sum(tc), pct_sum=100 * sum(tc) / sum(te),
                         pct_med=100 * _med([x / y for x, y in zip(tc, te)]),
                         recovered=100 * (e - ln) / (e - a) if e > a else float("nan"))
    fc = [r["find_cleanup_t"] for r in recs]
    out["find_cleanup"] = dict(pct_sum=100 * (sum(fc) / sum(te) - 1),
                               pct_med=100 * _med([x / y - 1 for x, y in zip(fc, te)]))
    return out


def groups(recs):
    cats = [c for c in B.CATEGORY_ORDER if any(r["category"] == c for r in recs)]
    g = {c: [r for r in recs if r["category"] == c] for c in cats}
    rnd = [r for r in recs if r["category"] in B.RANDOM_CATS]
    if rnd:
        g["random maps"] = rnd
    mv = [r for r in recs if r["category"] in B.MOVINGAI_CATS]
    if mv:
        g["MovingAI all"] = mv
    g["all"] = recs
    return g


def tables(summ):
    f = B.fmt
    T = []
    rows = []
    for c, s in summ.items():
        d = s["default"]
        rows.append([c, s["queries"], f(s["astar_len"], ".0f"), f(s["era_over"], ".2f"), f(d["over"], ".3f"),
                     f(d["recovered"], ".0f"), f(s["era_opt"]), f(d["opt"]),
                     f(d["pct_med"], ".1f"), f(d["pct_sum"], ".1f"),
                     f(s["find_cleanup"]["pct_med"], ".1f"), f(s["find_cleanup"]["pct_sum"], ".1f")])
    T.append(("ERA* + clean-up (default: straightening, 2 passes) vs exact A*: total length over A* "
              "(sum of lengths / sum of A* lengths - 1), % optimal paths, clean-up time as % of ERA*'s search",
              ["category", "queries", "A* total len", "ERA* over A* %", "ERA*+clean-up over A* %",
               "extra length recovered %", "ERA* %opt", "ERA*+clean-up %opt",
               "cleanup_cells time % (median)", "% (totals)",
               "find(cleanup=True) over find() % (median)", "% (totals)"], rows))
    rows = []
    for c, s in summ.items():
        row = [c]
        for name in CONFIGS:
            row += [f(s[name]["over"], ".3f"), f(s[name]["opt"]), f(s[name]["pct_med"], ".1f"),
                    f(s[name]["pct_sum"], ".1f")]
        rows.append(row)
    hdr = ["category"]
    for name in CONFIGS:
        hdr += [f"{name}: over A* %", "%opt", "time % med", "time % tot"]
    T.append(("Configurations: default = `cleanup_cells(cells, searcher)`; 1 pass = `passes=1`; "
              "+tube r = `radius=r` (exact A* in the corridor of Chebyshev radius r, then straightening again)",
              hdr, rows))
    return T


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="smoke run: 100/500 random, 5 MovingAI maps, 10 pairs")
    ap.add_argument("--out", default="docs/bench")
    ap.add_argument("--pairs", type=int, default=None, help="pairs per map (default 30, 10 with --quick)")
    ap.add_argument("--sizes", type=int, nargs="*", default=[100, 500, 1000, 2000], help="random map sizes")
    ap.add_argument("--half-2000", action="store_true", help="only 3 of the 6 map variants at 2000x2000")
    ap.add_argument("--no-movingai", action="store_true")
    ap.add_argument("--repeat", type=int, default=3, help="time each call N times, keep the minimum")
    ap.add_argument("--seed", type=int, default=20240601, help="bench_search's seed (same queries)")
    ap.add_argument("--wall", action="store_true", help="time with wall clock, not this thread's CPU time")
    args = ap.parse_args(argv)
    global CLOCK
    if args.wall:
        CLOCK = time.perf_counter
    if args.pairs is None:
        args.pairs = 10 if args.quick else 30
    out = Path(args.out)
    if not out.is_absolute():
        out = Path.cwd() / out
    out.mkdir(parents=True, exist_ok=True)

    t_start = time.perf_counter()
    started = _dt.datetime.now().astimezone().isoformat(timespec="seconds")
    info = B.machine_info()
    era_route.warmup()
    maps, note = B.build_maps(args, np.random.default_rng(args.seed))
    notes = [note] if note else []
    print(f"{len(maps)} maps, {sum(len(m['pairs']) for m in maps)} queries")
    recs = []
    for m in maps:
        t0 = time.perf_counter()
        r = run_map(m, args.repeat)
        recs += r
        print(f"  {m['category']:10s} {m['name']:24s} {len(r):3d} q ({time.perf_counter() - t0:5.1f} s)", flush=True)
    summ = {c: summarize(rs) for c, rs in groups(recs).items()}
    T = tables(summ)
    elapsed = time.perf_counter() - t_start
    text = []
    for title, h, rows in T:
        text += ["", title, B.render(h, rows)]
    print("\n".join(text))

    cmd, shown = B.repro_command("bench_cleanup.py", argv, args.out)
    md = [f"<!-- generated by benchmarks/bench_cleanup.py on {started}; do not edit by hand -->",
          f"Command: `{cmd}`{B.SCRATCH_NOTE if shown == B.SCRATCH else ''}  ",
          f"Started {started}, {elapsed:.0f} s wall; machine: {info.get('cpu_model', info['processor'])}, "
          f"{info['cpus']} cores, load avg at start {tuple(round(x, 2) for x in info.get('loadavg_start', ()))}; "
          f"numpy {info['numpy']}, numba {info['numba']}.  ",
          f"{len(maps)} maps, {len(recs)} queries (bench_search's maps, seed and pairs), each timed call the "
          f"minimum of {args.repeat} ({'wall' if args.wall else 'thread CPU'} time); times include the Python call. Every cleaned path was checked: legal, "
          f"same end nodes, never longer than ERA*'s."]
    for title, h, rows in T:
        md += ["", f"**{title}**", "", B.render(h, rows, md=True)]
    if notes:
        md += ["", "Notes:"] + [f"- {n}" for n in notes]
    (out / "cleanup_table.md").write_text("\n".join(md) + "\n")
    with open(out / "cleanup_results.json", "w") as fh:
        json.dump(dict(started=started, elapsed_s=elapsed, command=cmd, args=vars(args) | {"out": shown}, machine=info,
                       configs=CONFIGS, summary=summ, queries=recs), fh, indent=1)
    print(f"\nwrote {out}/cleanup_table.md, cleanup_results.json ({elapsed:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
