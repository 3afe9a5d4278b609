"""Router benchmark: whole-design routing with ERA*, RA* and A* on seeded two-layer designs.

    python benchmarks/bench_route.py [--quick] [--algorithms era,ra,astar] [--out docs/bench/route_table.md]

Two families of generated designs (M1 10/0, M2 20/0, via V1 15/0; pitch 1 um, wire 0.4,
spacing 0.4, via_cost 3), all seeded, so every run routes the same nets:

* ``scale``: die N x N um = N x N nodes for N = 200, 500, 1000, 2000, the number of nets
  and obstacles proportional to the area (NETS_PER_200SQ nets and OBST_PER_200SQ rect
  obstacles per 200 x 200 nodes; obstacles on both layers or on M1 / M2 only). 2-4 pin nets,
  pins on an 8 um lattice (at a node), mostly short nets (pins within 4 lattice cells of the
  first), some medium ones (within 12 cells). Measures throughput at a constant density.
* ``flat``: the *same* 50 nets (same pin coordinates, each net 20-40 pitches of half
  perimeter) and the same 3 obstacles, in the lower-left 160 x 160 um of dies of N = 200 ..
  2000. Only the die grows, so the per-net time and expansions must not grow with it; the
  table reports time(2000)/time(200) per net (median over nets, and the spread).

For each design and algorithm: nets routed / failed, total length, vias, median and p90
time per net (NetResult.time_s), nets per second over the routing phase only
(timings["route"]), median expansions per net, expansions per second (sum of expansions /
routing phase), and the time split (load_design, rasterise = Router setup incl. pin
reservation, route). Then ERA* and RA* against A*: wirelength and routing-time ratios.
Prints aligned plain-text tables and writes a markdown file.

``--quick``: N = 200 and 500 only, one repetition of the flat family.

``--grid-scale`` (its own table, docs/bench/scale_table.md): the flat family's nets on
500 x 500, 2000 x 2000 and 4000 x 4000 x 2 grids (time per net, ratio largest/smallest)
and 2000 nets of 2-4 pins on 2000 x 2000 x 2 (nets/s), each design in a fresh process,
with the peak memory (tracemalloc: bytes per grid node; and the process's max RSS).

``--congested`` (its own table, docs/bench/ripup_table.md): the ``congested`` family
(`make_congested`: walls with narrow gaps, nets contesting them) of N = 300, 600, 1200
(``--sizes``), routed without rip-up, with it, and with it but no per-net limits: nets
routed after the first pass and after rip-up, rip-up work against its budget, the per-net
distribution of rip-up work, wall and CPU time.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import os
import platform
import random
import resource
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

import era_route as er  # noqa: E402

SEED = 20250301
CELL = 8  # um; pin lattice (a pin sits at the centre node of an 8 x 8 cell)
NETS_PER_200SQ = 60  # 6000 nets at 2000 x 2000: keeps the full run near 5 minutes on 2 cores
OBST_PER_200SQ = 4
SIZES_FULL = (200, 500, 1000, 2000)
SIZES_QUICK = (200, 500)
FLAT_NETS = 50
FLAT_REGION = 160  # um: the lower-left region holding the flat family's nets
FLAT_REPEATS = 3  # routing repetitions per flat design (per-net median over them)


# --------------------------------------------------------------------------------------
# design generation
# --------------------------------------------------------------------------------------
def _base(name: str, n: int, desc: str) -> dict[str, Any]:
    return {
        "name": name,
        "description": desc,
        "units": "um",
        "die": [0, 0, n, n],
        "grid": {"pitch": 1.0},
        "rules": {"wire_width": 0.4, "spacing": 0.4, "via_cost": 3.0},
        "layers": [{"name": "M1", "gds": [10, 0]}, {"name": "M2", "gds": [20, 0]}],
        "vias": [{"name": "V1", "gds": [15, 0], "size": 0.4}],
        "obstacles": [],
        "nets": [],
    }


def _node(i: int, j: int) -> tuple[float, float]:
    """The node at the centre of lattice cell (i, j) (nodes are at k + 0.5)."""
    return (i * CELL + CELL / 2 + 0.5, j * CELL + CELL / 2 + 0.5)


def _obstacles(rng: random.Random, count: int, ci_lo: int, ci_hi: int, cj_lo: int, cj_hi: int,
               reserved: set, blocked: set) -> list[dict[str, Any]]:
    """Rect obstacles made of whole lattice cells shrunk by 1 um, each with a free ring of
    cells (no other obstacle there; no pin in its own cells)."""
    out: list[dict[str, Any]] = []
    tries = 0
    while len(out) < count and tries < 50 * count + 100:
        tries += 1
        w, h = rng.randint(1, 5), rng.randint(1, 5)
        if ci_hi - w <= ci_lo or cj_hi - h <= cj_lo:
            continue
        ci, cj = rng.randint(ci_lo, ci_hi - w), rng.randint(cj_lo, cj_hi - h)
        ring = {(i, j) for i in range(ci - 1, ci + w + 1) for j in range(cj - 1, cj + h + 1)}
        if ring & reserved:
            continue
        blocked |= {(i, j) for i in range(ci, ci + w) for j in range(cj, cj + h)}
        reserved |= ring
        ob: dict[str, Any] = {"rect": [ci * CELL + 1, cj * CELL + 1, (ci + w) * CELL - 1, (cj + h) * CELL - 1]}
        layer = rng.choice([None, "M1", "M2"])
        if layer is not None:
            ob["layer"] = layer
        out.append(ob)
    return out


def make_scale(n: int, seed: int = SEED, nets: int | None = None) -> dict[str, Any]:
    """Constant-density design on an n x n node die (`nets`: that many nets instead)."""
    rng = random.Random(seed * 7919 + n)
    cells = n // CELL
    area = (n / 200.0) ** 2
    n_nets = nets if nets is not None else max(1, round(NETS_PER_200SQ * area))
    n_obst = max(1, round(OBST_PER_200SQ * area))
    name = f"scale{n}" if nets is None else f"many{n}"
    d = _base(name, n, f"bench_route scale family: {n} x {n} nodes, {n_nets} nets, seed {seed}")
    blocked: set = set()
    reserved: set = set()
    d["obstacles"] = _obstacles(rng, n_obst, 1, cells - 1, 1, cells - 1, reserved, blocked)
    free = [(i, j) for i in range(cells) for j in range(cells) if (i, j) not in blocked]
    used: set = set()

    def near(ci: int, cj: int, radius: int):
        for _ in range(60):
            i, j = ci + rng.randint(-radius, radius), cj + rng.randint(-radius, radius)
            if 0 <= i < cells and 0 <= j < cells and (i, j) not in blocked and (i, j) not in used:
                return (i, j)
        return None

    nets: list[dict[str, Any]] = []
    while len(nets) < n_nets:
        k = rng.choices([2, 3, 4], weights=[50, 35, 15])[0]
        radius = rng.randint(1, 4) if rng.random() < 0.8 else rng.randint(5, 12)
        first = rng.choice(free)
        if first in used:
            continue
        sites = [first]
        used.add(first)
        for _ in range(k - 1):
            s = near(*first, radius)
            if s is None:
                break
            sites.append(s)
            used.add(s)
        if len(sites) < 2:
            used.discard(first)
            continue
        pins = [{"at": list(_node(i, j)), "layer": "M1" if rng.random() < 0.6 else "M2"} for i, j in sites]
        nets.append({"name": f"n{len(nets):05d}", "pins": pins})
    d["nets"] = nets
    return d


CONG_LATTICE = 4  # um: the congested family's pin lattice


CONG_NETS_PER_300SQ = 150  # the congested family's density: nets per 300 x 300 nodes
CONG_GAP_PITCH = 75  # nodes of wall per gap


def make_congested(n: int, seed: int = SEED, walls: int | None = None, gap_tracks: int = 6,
                   nets: int | None = None) -> dict[str, Any]:
    """A congested design that needs rip-up: an n x n node die cut by `walls` vertical walls
    (default one every CONG_GAP_PITCH nodes; 4 um thick, on both layers), each open only at
    a gap of `gap_tracks` tracks every CONG_GAP_PITCH nodes; nets of 2-3 pins on a 4 um lattice (CONG_NETS_PER_300SQ per
    300 x 300 nodes, or `nets`), 60 % of them crossing one wall from the region on its left
    to the one on its right near a gap (so the gaps' tracks are contested), the rest short
    nets inside one region (pins within 6 lattice cells), half of those at a gap's mouth."""
    rng = random.Random(seed * 104729 + n)
    n_nets = nets if nets is not None else round(CONG_NETS_PER_300SQ * (n / 300) ** 2)
    gaps = max(1, n // CONG_GAP_PITCH)
    walls = walls if walls is not None else max(1, n // CONG_GAP_PITCH - 1)
    d = _base(f"congested{n}", n, f"bench_route congested family: {n} x {n} nodes, {walls} walls with {gaps} "
                                  f"gaps of {gap_tracks} tracks, {n_nets} nets, seed {seed}")
    xs = [round((k + 1) * n / (walls + 1)) for k in range(walls)]
    gap_ys: list[list[int]] = []
    for x in xs:
        band = n // gaps
        ys = [b * band + rng.randint(gap_tracks + 4, band - 2 * gap_tracks - 4) for b in range(gaps)]
        gap_ys.append(ys)
        lo = 0
        for y in ys + [n]:
            if y > lo:
                d["obstacles"].append({"rect": [x - 2, lo, x + 2, y]})
            lo = y + gap_tracks
    step = CONG_LATTICE
    cells = n // step
    wall_cells = {x // step + dx for x in xs for dx in (-1, 0, 1)}
    used: set[tuple[int, int]] = set()
    bounds = [0] + [x // step for x in xs] + [cells]

    def pick(i_lo: int, i_hi: int, j_lo: int, j_hi: int) -> tuple[int, int] | None:
        for _ in range(60):
            i = rng.randint(max(i_lo, 0), min(i_hi, cells - 1))
            j = rng.randint(max(j_lo, 0), min(j_hi, cells - 1))
            if i not in wall_cells and (i, j) not in used:
                return (i, j)
        return None

    out: list[dict[str, Any]] = []
    tries = 0
    while len(out) < n_nets and tries < 100 * n_nets:
        tries += 1
        k = rng.choices([2, 3], weights=[70, 30])[0]
        if rng.random() < 0.6:  # across wall w, near one of its gaps
            w = rng.randrange(walls)
            gy = rng.choice(gap_ys[w]) // step
            spread = rng.randint(2, 10)
            sites = [pick(bounds[w], bounds[w + 1] - 2, gy - spread, gy + spread),
                     pick(bounds[w + 1] + 2, bounds[w + 2], gy - spread, gy + spread)]
            if k == 3:
                sites.append(pick(bounds[w], bounds[w + 2], gy - spread, gy + spread))
        else:  # local, often at a gap's mouth
            r = rng.randrange(walls + 1)
            if rng.random() < 0.5 and r < walls:
                ci, cj = bounds[r + 1] - 3, rng.choice(gap_ys[r]) // step
            else:
                ci, cj = rng.randint(bounds[r], bounds[r + 1] - 1), rng.randrange(cells)
            first = pick(ci, ci, cj, cj) or pick(ci - 2, ci + 2, cj - 2, cj + 2)
            sites = [first] + [pick(ci - 6, ci + 6, cj - 6, cj + 6) for _ in range(k - 1)] if first else [None]
        sites = [s for s in sites if s is not None]
        if len(set(sites)) < 2 or len(set(sites)) < len(sites):
            continue
        used |= set(sites)
        pins = [{"at": [i * step + step / 2 + 0.5, j * step + step / 2 + 0.5],
                 "layer": "M1" if rng.random() < 0.5 else "M2"} for i, j in sites]
        out.append({"name": f"c{len(out):05d}", "pins": pins})
    d["nets"] = out
    return d


def _flat_content(seed: int = SEED) -> tuple[list, list]:
    """The flat family's fixed obstacles and 50 nets, all inside [0, FLAT_REGION]^2."""
    rng = random.Random(seed + 1)
    cells = FLAT_REGION // CELL  # 20
    blocked: set = set()
    reserved: set = set()
    obstacles = _obstacles(rng, 3, 2, cells - 2, 2, cells - 2, reserved, blocked)
    used: set = set()
    nets: list[dict[str, Any]] = []
    tries = 0
    while len(nets) < FLAT_NETS and tries < 100_000:
        tries += 1
        k = rng.choices([2, 3, 4], weights=[50, 35, 15])[0]
        first = (rng.randint(1, cells - 2), rng.randint(1, cells - 2))
        if first in used or first in blocked:
            continue
        sites = [first]
        for _ in range(k - 1):
            for _ in range(60):
                s = (first[0] + rng.randint(-4, 4), first[1] + rng.randint(-4, 4))
                if (0 <= s[0] < cells and 0 <= s[1] < cells and s not in blocked and s not in used
                        and s not in sites):
                    sites.append(s)
                    break
        if len(sites) < 2:
            continue
        xs = [i * CELL for i, _ in sites]
        ys = [j * CELL for _, j in sites]
        hpwl = (max(xs) - min(xs)) + (max(ys) - min(ys))
        if not 20 <= hpwl <= 40:  # nets of ~20-40 pitches
            continue
        used |= set(sites)
        pins = [{"at": list(_node(i, j)), "layer": "M1" if rng.random() < 0.6 else "M2"} for i, j in sites]
        nets.append({"name": f"f{len(nets):02d}", "pins": pins})
    return obstacles, nets


def make_flat(n: int, seed: int = SEED) -> dict[str, Any]:
    obstacles, nets = _flat_content(seed)
    d = _base(f"flat{n}", n, f"bench_route flat family: the same {len(nets)} nets in the lower-left "
                             f"{FLAT_REGION} um of a {n} x {n} node die, seed {seed}")
    d["obstacles"] = obstacles
    d["nets"] = nets
    return d


# --------------------------------------------------------------------------------------
# running
# --------------------------------------------------------------------------------------
def _pct(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    return float(np.percentile(np.asarray(values, dtype=float), q))


def run_one(data: dict[str, Any], algorithm: str) -> dict[str, Any]:
    t0 = time.perf_counter()
    design = er.load_design(data)
    t_load = time.perf_counter() - t0
    f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    res = er.route(design, algorithm=algorithm)
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0
    nets = res.nets
    times = [r.time_s for r in nets]
    exps = [r.expanded for r in nets]
    t_route = res.timings.get("route", float("nan"))
    routed = sum(r.status == "routed" for r in nets)
    return {
        "design": data["name"],
        "nodes": design.die[2] * design.die[3],
        "algorithm": algorithm,
        "nets": len(nets),
        "routed": routed,
        "failed": len(nets) - routed,
        "length": res.total_length,
        "vias": res.total_vias,
        "t_med": statistics.median(times) if times else float("nan"),
        "t_p90": _pct(times, 90),
        "nets_s": len(nets) / t_route if t_route > 0 else float("nan"),
        "exp_med": statistics.median(exps) if exps else 0,
        "exp_s": sum(exps) / t_route if t_route > 0 else float("nan"),
        "t_load": t_load,
        "t_raster": res.timings.get("rasterise", float("nan")),
        "t_route": t_route,
        "faults": faults,
        "per_net": {r.name: (r.time_s, r.expanded, r.status, r.length) for r in nets},
    }


def _fmt_table(headers: list[str], rows: list[list[str]]) -> tuple[str, str]:
    """(plain aligned text, markdown) of one table."""
    w = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(headers)]
    num = [all(_is_num(r[i]) for r in rows) for i in range(len(headers))]

    def line(cells):
        return "  ".join(c.rjust(w[i]) if num[i] else c.ljust(w[i]) for i, c in enumerate(cells))

    plain = "\n".join([line(headers), line(["-" * x for x in w])] + [line(r) for r in rows])
    md = "\n".join(["| " + " | ".join(headers) + " |",
                    "|" + "|".join("---:" if num[i] else "---" for i in range(len(headers))) + "|"]
                   + ["| " + " | ".join(r) + " |" for r in rows])
    return plain, md


def _is_num(s: str) -> bool:
    try:
        float(s.rstrip("x%M"))
        return True
    except ValueError:
        return s in ("-", "nan")


def _ms(x: float) -> str:
    return f"{x * 1e3:.2f}"


# --------------------------------------------------------------------------------------
# grid scale and memory (--grid-scale): every design in a fresh process
# --------------------------------------------------------------------------------------
GRID_SIZES = (500, 2000, 4000)
MANY_N, MANY_NETS = 2000, 2000


def _measure(spec: str, repeats: int) -> dict[str, Any]:
    """Route one design `repeats` times untraced (times), then once under tracemalloc (peak
    bytes of every Python and numpy allocation made by load + route). In its own process."""
    import tracemalloc

    fam, n = spec.split(":")
    n = int(n)
    data = make_flat(n) if fam == "flat" else make_scale(n, nets=MANY_NETS)
    er.warmup()
    reps = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = er.route(er.load_design(data), algorithm="era")
        wall = time.perf_counter() - t0
        reps.append((wall, res))
    base = reps[0][1]
    per_net = {r.name: [x[1].nets[k].time_s for x in reps] for k, r in enumerate(base.nets)}
    for _, res in reps:  # deterministic: every repetition routes the same
        assert [(r.name, r.status, r.length) for r in res.nets] == [(r.name, r.status, r.length) for r in base.nets]
    design = er.load_design(data)
    tracemalloc.start()
    er.route(design, algorithm="era")
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    L, R, C = 2, n + 1, n + 1  # nodes per layer: die 0..n at pitch 1
    pins = [len(net["pins"]) for net in data["nets"]]
    return {
        "design": data["name"], "n": n, "nodes": L * R * C, "nets": len(base.nets),
        "pins": {str(k): pins.count(k) for k in sorted(set(pins))},
        "routed": sum(r.status == "routed" for r in base.nets), "length": base.total_length,
        "per_net_med": {k: statistics.median(v) for k, v in per_net.items()},
        "per_net_min": {k: min(v) for k, v in per_net.items()},
        "t_route": statistics.median(x[1].timings["route"] for x in reps),
        "t_raster": statistics.median(x[1].timings["rasterise"] for x in reps),
        "wall": statistics.median(x[0] for x in reps),
        "exp_med": statistics.median(r.expanded for r in base.nets),
        "peak_traced": peak,
        "maxrss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
    }


def grid_scale_main(args: argparse.Namespace, argv: list[str] | None) -> int:
    """Time per net and memory on growing grids, nets/s with many multi-pin nets."""
    import json
    import subprocess

    sizes = tuple(int(s) for s in args.sizes.split(",")) if args.sizes else GRID_SIZES
    repeats = args.repeats if args.repeats is not None else FLAT_REPEATS
    specs = [f"flat:{n}" for n in sizes] + ([] if args.no_many else [f"many:{MANY_N}"])
    t_start = time.perf_counter()
    runs = []
    for spec in specs:
        proc = subprocess.run([sys.executable, __file__, "--one", spec, "--repeats", str(repeats)],
                              capture_output=True, text=True, check=True)
        r = json.loads(proc.stdout.strip().splitlines()[-1])
        runs.append(r)
        print(f"  {r['design']:<10} {r['routed']}/{r['nets']} routed  route {r['t_route']:.2f}s  "
              f"raster {r['t_raster']:.2f}s  peak {r['peak_traced'] / 2**20:.0f} MiB", flush=True)
    total = time.perf_counter() - t_start

    flat = [r for r in runs if r["design"].startswith("flat")]
    base = flat[0] if flat else None
    headers = ["design", "grid", "nodes", "nets", "routed", "med ms/net", "min-of-reps med ms/net",
               f"per-net t/t({base['n'] if base else '-'}) med", "p90", "med exp/net", "raster s", "route s",
               "nets/s", "peak traced MiB", "bytes/node", "max RSS MiB"]
    rows = []
    for r in runs:
        med = statistics.median(r["per_net_med"].values())
        mmed = statistics.median(r["per_net_min"].values())
        if base is not None and r["design"].startswith("flat"):
            ratios = [r["per_net_min"][k] / base["per_net_min"][k] for k in base["per_net_min"]
                      if base["per_net_min"][k] > 0]
            rmed, r90 = f"{statistics.median(ratios):.2f}", f"{_pct(ratios, 90):.2f}"
        else:
            rmed = r90 = "-"
        rows.append([r["design"], f"{r['n']}x{r['n']}x2", f"{r['nodes'] / 1e6:.1f}M", str(r["nets"]),
                     str(r["routed"]), _ms(med), _ms(mmed), rmed, r90, f"{r['exp_med']:.0f}",
                     f"{r['t_raster']:.2f}", f"{r['t_route']:.2f}", f"{r['nets'] / r['t_route']:.0f}",
                     f"{r['peak_traced'] / 2**20:.0f}", f"{r['peak_traced'] / r['nodes']:.1f}",
                     f"{r['maxrss'] / 2**20:.0f}"])
    plain, md_table = _fmt_table(headers, rows)
    summary = []
    if len(flat) >= 2:
        lo, hi = flat[0], flat[-1]
        summary.append(f"time per net {hi['n']}x{hi['n']}x2 / {lo['n']}x{lo['n']}x2 (same {lo['nets']} nets): "
                       f"ratio of median per-net times "
                       f"{statistics.median(hi['per_net_med'].values()) / statistics.median(lo['per_net_med'].values()):.2f}, "
                       f"min-of-repetitions "
                       f"{statistics.median(hi['per_net_min'].values()) / statistics.median(lo['per_net_min'].values()):.2f}")
    for r in runs:
        if r["design"].startswith("many"):
            summary.append(f"{r['design']}: {r['nets']} nets (pins per net: "
                           + ", ".join(f"{k}: {v}" for k, v in r["pins"].items())
                           + f") on {r['n']}x{r['n']}x2, {r['routed']} routed, {r['nets'] / r['t_route']:.0f} nets/s over "
                           f"the routing phase ({r['t_route']:.2f} s), {r['nets'] / r['wall']:.0f} nets/s including load "
                           f"and setup ({r['wall']:.2f} s)")
    now = _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    cmd = "python benchmarks/bench_route.py " + " ".join(argv if argv is not None else sys.argv[1:])
    import numba
    machine = (f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
               f"numpy {np.__version__}, numba {numba.__version__}, {platform.system()} {platform.release()}")
    print(f"\ncommand: {cmd}\nmachine: {machine}\ndate: {now}\ntotal wall time: {total:.0f} s\n")
    print(plain)
    print("\n".join(summary))
    md = [
        "# Grid scale and memory (`benchmarks/bench_route.py --grid-scale`)",
        "",
        f"* command: `{cmd}`",
        f"* machine: {machine} (shared and noisy: times are medians over {repeats} repetitions)",
        f"* date: {now}; total wall time {total:.0f} s",
        "",
        f"`flatN`: the same {FLAT_NETS} nets (2-4 pins, half perimeter 20-40 pitches) and 3 obstacles in the "
        f"lower-left {FLAT_REGION} um of an N x N um die, 2 layers, pitch 1 um: only the grid grows. "
        f"`many{MANY_N}`: {MANY_NETS} nets of 2-4 pins spread over a {MANY_N} x {MANY_N} um die (the scale "
        "family's generator). Each design is routed in a fresh process (`era_route.route`, ERA*): "
        f"{repeats} repetitions without tracing for the times, then one under `tracemalloc` for the peak.",
        "",
        "Columns: `med ms/net` = median over nets of the per-net median over repetitions (`NetResult.time_s`); "
        "`min-of-reps` uses each net's fastest repetition (robust to other jobs taking the core); "
        "`per-net t/t(N0)` = per-net ratio (min-of-reps) against the smallest grid, median and p90 over the nets; "
        "`nets/s` over the routing phase; `peak traced` = tracemalloc peak of load + route (every numpy array "
        "and Python object; the interpreter and the compiled kernels are not counted); `bytes/node` = that "
        "over the grid nodes (both layers); `max RSS` = the process's peak resident size, including about "
        "200 MiB of interpreter, Numba/LLVM, KLayout and Shapely.",
        "",
        md_table,
        "",
        *[f"* {s}" for s in summary],
        "",
    ]
    args.scale_out.parent.mkdir(parents=True, exist_ok=True)
    args.scale_out.write_text("\n".join(md) + "\n", encoding="utf-8")
    print(f"\nwrote {args.scale_out}")
    return 0


CONG_SIZES = (300, 600, 1200)
CONG_MODES = (("no rip-up", {"ripup": False}), ("rip-up, per-net limits", {}),
              ("rip-up, no per-net limits", {"ripup_net_effort": None}))
CONG_MODE_KEYS = {"off": 0, "limits": 1, "nolimits": 2}  # --modes


def congested_main(args: argparse.Namespace, argv: list[str] | None) -> int:
    """The congested family without rip-up, with it (the default per-net limits) and with
    it but no per-net limits (`ripup_net_effort=None`: the budget checked only between
    trials, searches free to take the whole grid); one table (docs/bench/ripup_table.md)."""
    from era_route.outputs.report import distribution

    sizes = tuple(int(v) for v in args.sizes.split(",")) if args.sizes else CONG_SIZES
    modes = [CONG_MODES[CONG_MODE_KEYS[k.strip()]] for k in args.modes.split(",")]
    er.warmup()
    t_start = time.perf_counter()
    rows = []
    for n in sizes:
        data = make_congested(n, walls=args.walls, nets=args.nets)
        design = er.load_design(data)
        for label, opts in modes:
            w0, c0 = time.perf_counter(), time.process_time()
            res = er.route(design, **opts)
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
            rip = res.ripup
            first_routed = n_routed = len(res.nets) - len(res.failed)
            if rip.enabled:  # the first pass's count: the same run without rip-up (deterministic)
                first_routed = next((r["after"] for r in rows if r["design"] == data["name"]
                                     and r["mode"] == "no rip-up"), "-")
            per = distribution(rip.work_by_net)
            rows.append({"design": data["name"], "description": data["description"], "n": n,
                         "nets": len(res.nets), "mode": label,
                         "first": first_routed, "after": n_routed, "first_work": sum(res.first_pass_expanded or []),
                         "work": rip.work, "budget": rip.budget, "attempts": rip.attempts,
                         "accepted": rip.accepted, "capped": rip.capped, "stopped": rip.stopped,
                         "p50": per["p50"], "p90": per["p90"], "max": per["max"], "wall": wall, "cpu": cpu})
            r = rows[-1]
            print(f"  {r['design']:<14} {label:<26} {r['after']}/{r['nets']} routed  work {r['work']:,}"
                  f" / {r['budget']:,}  wall {wall:.1f}s  cpu {cpu:.1f}s", flush=True)
    total = time.perf_counter() - t_start
    headers = ["design", "nets", "mode", "first pass routed", "after rip-up", "first-pass work", "rip-up work",
               "budget", "work/budget", "attempts", "kept", "capped", "stopped", "per-net p50", "p90", "max",
               "wall s", "CPU s"]
    table = [[r["design"], str(r["nets"]), r["mode"], str(r["first"]), str(r["after"]),
              f"{r['first_work'] / 1e6:.1f}M", f"{r['work'] / 1e6:.1f}M" if r["budget"] else "-",
              f"{r['budget'] / 1e6:.1f}M" if r["budget"] else "-",
              f"{r['work'] / r['budget']:.2f}" if r["budget"] else "-",
              str(r["attempts"]), str(r["accepted"]), str(r["capped"]), r["stopped"],
              f"{r['p50'] / 1e3:.0f}k", f"{r['p90'] / 1e3:.0f}k", f"{r['max'] / 1e3:.0f}k",
              f"{r['wall']:.1f}", f"{r['cpu']:.1f}"] for r in rows]
    plain, md_table = _fmt_table(headers, table)
    now = _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    cmd = "python benchmarks/bench_route.py " + " ".join(argv if argv is not None else sys.argv[1:])
    import numba
    machine = (f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
               f"numpy {np.__version__}, numba {numba.__version__}, {platform.system()} {platform.release()}")
    print(f"\ncommand: {cmd}\nmachine: {machine}\ndate: {now}\ntotal wall time: {total:.0f} s\n")
    print(plain)
    md = [
        "# Rip-up on congested designs (`benchmarks/bench_route.py --congested`)",
        "",
        f"* command: `{cmd}`",
        f"* machine: {machine} (shared and noisy: wall times vary with the other jobs, CPU times less)",
        f"* date: {now}; total wall time {total:.0f} s",
        "",
        f"`congestedN` (`make_congested`): an N x N x 2 grid (pitch 1 um) cut by vertical walls every "
        f"{CONG_GAP_PITCH} nodes, each open only at a 6-track gap every {CONG_GAP_PITCH} nodes; "
        f"{CONG_NETS_PER_300SQ} nets of 2-3 pins per 300 x 300 nodes, 60 % crossing one wall near a gap, the "
        "rest short nets, half of them at a gap's mouth. Each design routed three ways in one process: "
        "without rip-up; with it (defaults: at most `--ripup-effort` 10 times the first pass's nodes, each "
        "failed net's trials at most 4 times the work of the nets involved, searched in windows, never "
        "the whole grid); and with it but no per-net limits (`ripup_net_effort=None`, the behaviour before: the "
        "budget checked only between trials, searches free to take the whole grid)."
        + ("" if args.walls is None and args.nets is None else
           " Walls and nets here as `--walls` / `--nets` set them: "
           + "; ".join(sorted({r["description"] for r in rows})) + "."),
        "",
        "Columns: `first pass routed` = routed without rip-up; `rip-up work` = nodes expanded by rip-up "
        "(diagnosis, checks, attempts; `RipupSummary.work`) against its `budget`; `capped` = failed nets whose "
        "trials stopped at their own limit; `per-net` = nodes rip-up's trials expanded per failed net taken "
        "up (nearest-rank p50 / p90 / max, the report's `expansions.ripup`); wall and CPU time of "
        "`era_route.route` (rasterising, first pass, rip-up, diagnosis).",
        "",
        md_table,
        "",
    ]
    args.ripup_out.parent.mkdir(parents=True, exist_ok=True)
    args.ripup_out.write_text("\n".join(md) + "\n", encoding="utf-8")
    print(f"\nwrote {args.ripup_out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--congested", action="store_true",
                    help="rip-up on the congested family, with and without per-net limits (own table)")
    ap.add_argument("--ripup-out", type=Path, default=REPO / "docs" / "bench" / "ripup_table.md")
    ap.add_argument("--walls", type=int, default=None, help="--congested: walls per design (default: one every 75 nodes)")
    ap.add_argument("--nets", type=int, default=None, help="--congested: nets per design (default: 150 per 300 x 300)")
    ap.add_argument("--modes", default="off,limits,nolimits",
                    help="--congested: comma list of off (no rip-up), limits (the default), nolimits")
    ap.add_argument("--grid-scale", action="store_true",
                    help="time per net and memory on 500/2000/4000 grids and 2000 nets on 2000x2000 (own table)")
    ap.add_argument("--no-many", action="store_true", help="--grid-scale without the 2000-net design")
    ap.add_argument("--scale-out", type=Path, default=REPO / "docs" / "bench" / "scale_table.md")
    ap.add_argument("--one", default=None, help=argparse.SUPPRESS)  # internal: measure one design, print JSON
    ap.add_argument("--quick", action="store_true", help="N = 200, 500 only; 1 flat repetition")
    ap.add_argument("--algorithms", default="era,ra,astar", help="comma list of era, ra, astar")
    ap.add_argument("--sizes", default=None, help="comma list of die sizes (nodes per side)")
    ap.add_argument("--families", default="scale,flat", help="comma list of scale, flat")
    ap.add_argument("--repeats", type=int, default=None, help="flat family repetitions")
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "bench" / "route_table.md")
    args = ap.parse_args(argv)
    if args.one:
        import json
        print(json.dumps(_measure(args.one, args.repeats or 1)))
        return 0
    if args.grid_scale:
        return grid_scale_main(args, argv)
    if args.congested:
        return congested_main(args, argv)

    algs = [a.strip() for a in args.algorithms.split(",") if a.strip()]
    for a in algs:
        if a not in ("era", "ra", "astar"):
            ap.error(f"unknown algorithm {a!r}")
    sizes = (tuple(int(s) for s in args.sizes.split(",")) if args.sizes
             else SIZES_QUICK if args.quick else SIZES_FULL)
    families = [f.strip() for f in args.families.split(",")]
    repeats = args.repeats if args.repeats is not None else (1 if args.quick else FLAT_REPEATS)

    t_start = time.perf_counter()
    er.warmup()
    runs: list[dict[str, Any]] = []

    def log(msg: str) -> None:
        print(msg, flush=True)

    if "scale" in families:
        for n in sizes:
            data = make_scale(n)
            for a in algs:
                r = run_one(data, a)
                r["family"] = "scale"
                runs.append(r)
                log(f"  scale{n:<5} {a:<6} {r['routed']}/{r['nets']} routed  route {r['t_route']:.2f}s  "
                    f"raster {r['t_raster']:.2f}s  load {r['t_load']:.2f}s")

    flat: dict[tuple[int, str], dict[str, Any]] = {}
    flat_algs = list(algs)
    if "flat" in families:
        for n in sizes:
            data = make_flat(n)
            for a in flat_algs:
                reps = [run_one(data, a) for _ in range(repeats)]
                r = dict(reps[0])
                # per-net time: median over repetitions; everything else is deterministic
                r["per_net"] = {k: (statistics.median(x["per_net"][k][0] for x in reps),) + v[1:]
                                for k, v in reps[0]["per_net"].items()}
                # min over repetitions: robust to preemption by other jobs (noisy machine)
                r["per_net_min"] = {k: min(x["per_net"][k][0] for x in reps) for k in reps[0]["per_net"]}
                times = [v[0] for v in r["per_net"].values()]
                r["t_med"] = statistics.median(times)
                r["t_p90"] = _pct(times, 90)
                for key in ("t_route", "t_raster", "t_load", "faults"):
                    r[key] = statistics.median(x[key] for x in reps)
                r["nets_s"] = r["nets"] / r["t_route"]
                r["exp_s"] = sum(v[1] for v in r["per_net"].values()) / r["t_route"]
                r["family"] = "flat"
                runs.append(r)
                flat[(n, a)] = r
                log(f"  flat{n:<6} {a:<6} {r['routed']}/{r['nets']} routed  route {r['t_route']:.3f}s  "
                    f"median/net {_ms(r['t_med'])} ms  raster {r['t_raster']:.2f}s")
    total = time.perf_counter() - t_start

    # ---- main table
    headers = ["design", "nodes", "alg", "nets", "routed", "failed", "length um", "vias",
               "med ms/net", "p90 ms/net", "nets/s", "med exp/net", "exp/s", "load s",
               "raster s", "route s", "faults"]
    rows = []
    for r in runs:
        rows.append([r["design"], f"{r['nodes'] * 2 / 1e6:.2f}M", r["algorithm"], str(r["nets"]),
                     str(r["routed"]), str(r["failed"]), f"{r['length']:.0f}", str(r["vias"]),
                     _ms(r["t_med"]), _ms(r["t_p90"]), f"{r['nets_s']:.0f}", f"{r['exp_med']:.0f}",
                     f"{r['exp_s'] / 1e6:.2f}M", f"{r['t_load']:.2f}", f"{r['t_raster']:.2f}",
                     f"{r['t_route']:.2f}", f"{r['faults']:.0f}"])
    main_plain, main_md = _fmt_table(headers, rows)

    # ---- comparison against A*
    cmp_plain = cmp_md = ""
    if "astar" in algs and len(algs) > 1:
        by = {(r["design"], r["algorithm"]): r for r in runs}
        crow = []
        for r in runs:
            if r["algorithm"] == "astar" or "+" in r["algorithm"]:
                continue
            ref = by.get((r["design"], "astar"))
            if ref is None:
                continue
            both = [k for k, v in r["per_net"].items()
                    if v[2] == "routed" and ref["per_net"][k][2] == "routed"]
            len_a = sum(r["per_net"][k][3] for k in both)
            len_b = sum(ref["per_net"][k][3] for k in both)
            crow.append([r["design"], f"{r['algorithm']}/astar", f"{r['routed']}/{ref['routed']}",
                         f"{r['length'] / ref['length']:.4f}" if ref["length"] else "-",
                         f"{len_a / len_b:.4f}" if len_b else "-",
                         f"{r['t_route'] / ref['t_route']:.3f}",
                         f"{r['t_med'] / ref['t_med']:.3f}",
                         f"{r['exp_med'] / ref['exp_med']:.3f}" if ref["exp_med"] else "-"])
        cmp_plain, cmp_md = _fmt_table(
            ["design", "ratio", "routed", "total length", "length (nets both routed)",
             "route time", "median net time", "median expansions"], crow)

    # ---- flat-cost table
    flat_plain = flat_md = ""
    flat_summary: list[str] = []
    if flat:
        n0, n1 = min(sizes), max(sizes)
        frows = []
        for a in flat_algs:
            if (n0, a) not in flat:
                continue
            base = flat[(n0, a)]
            for n in sizes:
                r = flat[(n, a)]
                ratios = [r["per_net"][k][0] / base["per_net"][k][0] for k in base["per_net"]
                          if base["per_net"][k][0] > 0]
                mratios = [r["per_net_min"][k] / base["per_net_min"][k] for k in base["per_net_min"]
                           if base["per_net_min"][k] > 0]
                eratios = [r["per_net"][k][1] / base["per_net"][k][1] for k in base["per_net"]
                           if base["per_net"][k][1] > 0]
                frows.append([a, str(n), _ms(r["t_med"]), f"{statistics.median(ratios):.2f}",
                              f"{_pct(ratios, 10):.2f}", f"{_pct(ratios, 90):.2f}",
                              f"{statistics.median(mratios):.2f}", f"{_pct(mratios, 90):.2f}",
                              f"{r['exp_med']:.0f}", f"{min(eratios):.3f}-{max(eratios):.3f}",
                              f"{r['t_raster']:.2f}", f"{r['t_route'] * 1e3:.1f}", f"{r['faults']:.0f}"])
            r1 = flat[(n1, a)]
            ratios = [r1["per_net"][k][0] / base["per_net"][k][0] for k in base["per_net"]]
            mratios = [r1["per_net_min"][k] / base["per_net_min"][k] for k in base["per_net_min"]]
            flat_summary.append(
                f"{a}: per-net time({n1})/time({n0}) median {statistics.median(ratios):.2f} "
                f"(p10 {_pct(ratios, 10):.2f}, p90 {_pct(ratios, 90):.2f}); ratio of median net times "
                f"{r1['t_med'] / base['t_med']:.2f}; with min-of-repetitions per net: median "
                f"{statistics.median(mratios):.2f}, p90 {_pct(mratios, 90):.2f}; median expansions {base['exp_med']:.0f} -> {r1['exp_med']:.0f}")
        flat_plain, flat_md = _fmt_table(
            ["alg", "N", "med ms/net", f"t/t({n0}) med", "p10", "p90", "min-of-reps: med", "p90", "med exp/net",
             f"exp/exp({n0})", "raster s", "route ms (50 nets)", "faults"], frows)

    now = _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    cmd = "python benchmarks/bench_route.py" + (" " + " ".join(argv if argv is not None else sys.argv[1:])
                                                 if (argv if argv is not None else sys.argv[1:]) else "")
    machine = (f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
               f"numpy {np.__version__}, {platform.system()} {platform.release()}")
    import numba
    machine += f", numba {numba.__version__}"

    print()
    print(f"command: {cmd}\nmachine: {machine}\ndate: {now}\ntotal wall time: {total:.0f} s\n")
    print("Per design and algorithm (times per net = NetResult.time_s; nets/s, exp/s over the routing phase)")
    print(main_plain)
    if cmp_plain:
        print("\nAgainst A* (same design)")
        print(cmp_plain)
    if flat_plain:
        print(f"\nFlat per-net cost: the same {FLAT_NETS} nets in the lower-left {FLAT_REGION} um, die growing "
              f"(per-net time median over {repeats} repetitions)")
        print(flat_plain)
        print("\n".join(flat_summary))

    args.out.parent.mkdir(parents=True, exist_ok=True)
    md = [
        "# Router benchmark (`benchmarks/bench_route.py`)",
        "",
        f"* command: `{cmd}`",
        f"* machine: {machine} (shared and noisy: other jobs were running; times are medians)",
        f"* date: {now}; total wall time {total:.0f} s",
        "",
        "## How to run",
        "",
        "```",
        "python benchmarks/bench_route.py                 # full: N = 200, 500, 1000, 2000 (~5 min)",
        "python benchmarks/bench_route.py --quick         # N = 200, 500; one flat repetition",
        "python benchmarks/bench_route.py --algorithms era,astar --sizes 200,2000 --families flat",
        "```",
        "",
        "Designs (generated in the script, seeded): two layers M1 10/0, M2 20/0, via V1 15/0, pitch 1 um, "
        "wire 0.4, spacing 0.4, via_cost 3; die N x N um = N x N nodes per layer.",
        "",
        f"* **scale** family: {NETS_PER_200SQ} nets and {OBST_PER_200SQ} rect obstacles per 200 x 200 nodes "
        "(proportional to area), 2-4 pin nets, pins on an 8 um lattice, 80 % short (within 4 cells), "
        "20 % medium (within 12 cells); obstacles on both layers or M1/M2 only.",
        f"* **flat** family: the same {FLAT_NETS} nets (2-4 pins, half perimeter 20-40 pitches) and 3 obstacles "
        f"in the lower-left {FLAT_REGION} um, dies of growing N: isolates whether per-net cost grows with the grid.",
        "",
        "Columns: `nodes` = routing nodes (both layers); `med/p90 ms/net` from `NetResult.time_s`; `nets/s` and "
        "`exp/s` over the routing phase only (`timings['route']`); `load` = `load_design` of the dict, "
        "`raster` = `Router` setup (rasterise obstacles, searcher arrays, pin sites and reservation), "
        "`route` = routing all nets; `faults` = minor page faults during `route()` (setup + routing; the "
        "`Searcher` writes its scratch arrays at construction, so routing itself no longer faults pages in).",
        "",
        "## Per design and algorithm",
        "",
        main_md,
        "",
    ]
    if cmp_md:
        md += ["## ERA* and RA* against A*", "",
               "Ratios x/astar on the same design: total length (all routed nets), length over the nets "
               "routed by both, routing-phase time, median per-net time, median expansions.", "",
               cmp_md, ""]
    if flat_md:
        md += ["## Flat per-net cost (same nets, growing die)", "",
               f"Per-net time = median over {repeats} repetitions; `t/t({min(sizes)})` = per-net ratio against "
               f"the {min(sizes)} x {min(sizes)} die (median, p10, p90 over the {FLAT_NETS} nets); `min-of-reps` uses "
               f"each net's fastest repetition instead (robust to preemption: on this machine a net's wall time "
               f"jumps from ~1 ms to ~9 ms when another job takes the core, with unchanged CPU time).", "",
               flat_md, "", *[f"* {s}" for s in flat_summary], ""]
    args.out.write_text("\n".join(md) + "\n", encoding="utf-8")
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
