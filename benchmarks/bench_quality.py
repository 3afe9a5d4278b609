"""Routing quality benchmark: completion and wirelength on congested designs.

    python benchmarks/bench_quality.py [--quick] [--check] [--out docs/bench/quality_table.md]

Designs: `tests/designgen.py` (the generator of the random-design tests), seeded, with many
nets on little room: pitch 1 um, rules w = s = 0.4 or w = 0.3 / s = 0.5, 2-3 pin nets whose
pins of different nets are only 1.6 um apart, up to 4 rect obstacles.

* ``1 layer``: dies of 24-32 um per side, up to 30 nets, one routing layer (no crossings:
  many nets are topologically impossible, whatever the order);
* ``2 layers``: dies of 30 um per side, up to 40 nets, two layers and vias.

Tables (markdown, also printed):

1. per family, net order (every `era_route.ORDERS`, random with seed 1) and rip-up off/on
   (ERA*): nets routed (completion), total wirelength and vias of the routed nets, the
   wirelength ratio on/off over the nets routed in both runs (what rip-up's detours cost),
   rip-up attempts and kept attempts, median routing time per design;
2. per family, ERA* (without and with the clean-up pass), RA* and exact A* routing the whole
   design (order hpwl, rip-up on; clean-up on unless said):
   completion, wirelength and vias over the nets every algorithm routed, routing time (sum
   over the designs of the median of `repeats` runs), and the ratios against A*.

Routing results are deterministic, so only times are repeated. ``--check`` runs the
independent checker on every result (slower). ``--quick``: 5 designs per family, 1 repetition.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
for p in (REPO, REPO / "tests", HERE):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

import era_route as er  # noqa: E402
from bench_route import _fmt_table  # noqa: E402
from designgen import random_design  # noqa: E402

SEED0 = 1000
FAMILIES = {
    "1 layer": dict(size=(24, 32), layers=(1, 1), max_nets=30),
    "2 layers": dict(size=(30, 30), layers=(2, 2), max_nets=40),
}
COMMON = dict(max_obstacles=4, pins=(2, 3), obstacle_clearance=1.0, net_separation=1.6)
RANDOM_SEED = 1
# (label, algorithm, clean-up): the clean-up pass is on by default
ALGORITHMS = (("era, no clean-up", "era", False), ("era", "era", True), ("ra", "ra", True),
              ("astar", "astar", True))
BASE = "astar"


def family_designs(family: str, count: int) -> list[er.Design]:
    out = []
    for k in range(count):
        raw = random_design(SEED0 + k, **FAMILIES[family], **COMMON, name=f"q{k}")
        out.append(er.load_design(raw))
    return out


def run(design: er.Design, check: bool, **kwargs: Any) -> er.RoutingResult:
    result = er.route(design, **kwargs)
    if check:
        with tempfile.TemporaryDirectory() as tmp:
            gds = er.write_gds(result, Path(tmp) / "r.gds")
            report = er.check_gds(design, gds, failed_nets=[n.name for n in result.failed])
        if not report.ok:
            raise SystemExit(f"check failed on {design.name} {kwargs}: {report.summary()}")
    return result


def routed_lengths(result: er.RoutingResult) -> dict[str, tuple[float, int]]:
    return {n.name: (n.length, len(n.vias)) for n in result.nets if n.status == "routed"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="5 designs per family, 1 timing repetition")
    ap.add_argument("--designs", type=int, default=None, help="designs per family [default 20, quick 5]")
    ap.add_argument("--repeats", type=int, default=None, help="timing repetitions [default 3, quick 1]")
    ap.add_argument("--check", action="store_true", help="run check_gds on every result")
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "bench" / "quality_table.md")
    args = ap.parse_args(argv)
    count = args.designs or (5 if args.quick else 20)
    repeats = args.repeats or (1 if args.quick else 3)

    t_start = time.perf_counter()
    er.warmup()
    order_rows, alg_rows = [], []
    for family in FAMILIES:
        designs = family_designs(family, count)
        n_nets = sum(len(d.nets) for d in designs)
        print(f"{family}: {count} designs, {n_nets} nets", flush=True)
        for order in er.ORDERS:
            res: dict[bool, list[er.RoutingResult]] = {}
            for ripup in (False, True):
                res[ripup] = [run(d, args.check, order=order, seed=RANDOM_SEED, ripup=ripup) for d in designs]
            for ripup in (False, True):
                rs = res[ripup]
                routed = sum(len(r.nets) - len(r.failed) for r in rs)
                on_len = off_len = 0.0
                for off, on in zip(res[False], res[True]):
                    a, b = routed_lengths(off), routed_lengths(on)
                    both = set(a) & set(b)
                    off_len += sum(a[k][0] for k in both)
                    on_len += sum(b[k][0] for k in both)
                order_rows.append([
                    family, order + (f" (seed {RANDOM_SEED})" if order == "random" else ""),
                    "on" if ripup else "off", str(routed), f"{100.0 * routed / n_nets:.1f}%",
                    f"{sum(r.total_length for r in rs):.1f}", str(sum(r.total_vias for r in rs)),
                    f"{on_len / off_len:.4f}" if ripup and off_len else "-",
                    str(sum(r.ripup.attempts for r in rs)) if ripup else "-",
                    str(sum(r.ripup.accepted for r in rs)) if ripup else "-",
                    f"{statistics.median(r.timings['route'] for r in rs) * 1e3:.1f}",
                ])
            print(f"  {order:12s} routed off {order_rows[-2][3]} on {order_rows[-1][3]} of {n_nets}", flush=True)

        per_alg: dict[str, list[er.RoutingResult]] = {}
        times: dict[str, float] = {}
        labels = [label for label, _, _ in ALGORITHMS]
        for label, alg, cleanup in ALGORITHMS:
            per_alg[label], times[label] = [], 0.0
            for d in designs:
                ts = []
                for _ in range(repeats):
                    r = run(d, args.check and not ts, algorithm=alg, cleanup=cleanup)
                    ts.append(r.timings["route"])
                per_alg[label].append(r)
                times[label] += statistics.median(ts)
        common_len = {a: 0.0 for a in labels}
        common_vias = {a: 0 for a in labels}
        n_common = 0
        for k in range(len(designs)):
            maps = {a: routed_lengths(per_alg[a][k]) for a in labels}
            both = set.intersection(*(set(m) for m in maps.values()))
            n_common += len(both)
            for a in labels:
                common_len[a] += sum(maps[a][n][0] for n in both)
                common_vias[a] += sum(maps[a][n][1] for n in both)
        for a in labels:
            routed = sum(len(r.nets) - len(r.failed) for r in per_alg[a])
            alg_rows.append([
                family, a, str(routed), f"{100.0 * routed / n_nets:.1f}%", str(n_common),
                f"{common_len[a]:.1f}", str(common_vias[a]), f"{times[a]:.3f}",
                f"{common_len[a] / common_len[BASE]:.4f}" if common_len[BASE] else "-",
                f"{common_vias[a] / common_vias[BASE]:.3f}" if common_vias[BASE] else "-",
                f"{times[a] / times[BASE]:.2f}" if times[BASE] else "-",
            ])
    total = time.perf_counter() - t_start

    order_plain, order_md = _fmt_table(
        ["family", "order", "rip-up", "routed", "completion", "length um", "vias", "len on/off (both routed)",
         "attempts", "kept", "med route ms"], order_rows)
    alg_plain, alg_md = _fmt_table(
        ["family", "alg", "routed", "completion", "common nets", "length um (common)", "vias (common)",
         "route s", "length / A*", "vias / A*", "time / A*"], alg_rows)

    argv_ = argv if argv is not None else sys.argv[1:]
    cmd = "python benchmarks/bench_quality.py" + (" " + " ".join(argv_) if argv_ else "")
    import numba
    machine = (f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
               f"numpy {np.__version__}, numba {numba.__version__}, {platform.system()} {platform.release()}")
    now = _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    print(f"\ncommand: {cmd}\nmachine: {machine}\ndate: {now}\ntotal wall time: {total:.0f} s\n")
    print("Completion and wirelength per net order, rip-up off / on (ERA*)")
    print(order_plain)
    print("\nERA*, RA* and A* routing the whole design (order hpwl, rip-up on, clean-up on unless said)")
    print(alg_plain)

    fam = "; ".join(f"**{k}**: dies {v['size'][0]}-{v['size'][1]} um, up to {v['max_nets']} nets, "
                    f"{v['layers'][0]} layer(s)" for k, v in FAMILIES.items())
    md = [
        "# Routing quality benchmark (`benchmarks/bench_quality.py`)",
        "",
        f"* command: `{cmd}`",
        f"* machine: {machine} (shared and noisy: times are medians)",
        f"* date: {now}; total wall time {total:.0f} s",
        f"* designs: {count} per family from `tests/designgen.py` (seeds {SEED0}..{SEED0 + count - 1}), "
        f"pitch 1 um, 2-3 pin nets, pins of different nets 1.6 um apart, up to 4 obstacles; {fam}."
        + (" Every result passed `check_gds`." if args.check else ""),
        "",
        "## Net order and rip-up (ERA*)",
        "",
        "`routed` / `completion`: nets routed over all designs of the family; `length um`, `vias`: totals of "
        "the routed nets; `len on/off`: wirelength with rip-up over without, on the nets routed in both runs "
        "(the detours rip-up makes); `attempts` / `kept`: rip-up attempts and those kept (an attempt is kept "
        "only when it routes more nets than it ripped up); `med route ms`: median routing time per design.",
        "",
        order_md,
        "",
        "## ERA* against RA* and A* (order hpwl, rip-up on)",
        "",
        "Length and vias over the nets that every row routed (`common nets`); `route s`: routing "
        f"time summed over the designs (median of {repeats} run(s) each), rip-up included; clean-up on "
        "(the default) except in the first row; ratios against A* with clean-up.",
        "",
        alg_md,
        "",
    ]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(md) + "\n", encoding="utf-8")
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
