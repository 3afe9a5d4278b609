"""Reproduce the ERA* paper's evaluation with our three kernels (ERA*, RA*, A*) side by side,
plus peer libraries (libtcod, pyastar2d, scikit-image) and a plain Numba BFS "ceiling",
all on the same start/goal pairs in one run.

    PYTHONPATH=. python benchmarks/bench_search.py [--quick] [--out docs/bench]

Categories: random rectangular-obstacle maps 100x100 .. 2000x2000 (generated here, seeded),
and the MovingAI maps in <repo>/../shared/benchmarks/movingai grouped as mazes, rooms,
games, random512 (MovingAI's own random map, kept apart: its generator differs from the
paper's rectangles) and streets. See benchmarks/README.md and docs/benchmark.md.

Cost model: 8 moves, 1 orthogonal / sqrt(2) diagonal. Our kernels run with no corner cutting
(a diagonal needs both orthogonal neighbours free), and ERA* and A* also with corner cutting
on ("ERA* cc", "A* cc": a diagonal needs only its target free). Each peer is compared with
ERA* under the peer's own rule: tcod AStar, pyastar2d and scikit-image MCP cut corners, so
they are timed against ERA* cc; tcod CustomGraph does not, so against ERA*. Peers' paths are
re-measured with octile costs and checked for corner cuts.
"""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import gc
import json
import math
import os
import platform
import shlex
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

import movingai as mai  # noqa: E402
import era_route  # noqa: E402
from era_route import Searcher  # noqa: E402

SQRT2 = math.sqrt(2.0)
OPT_TOL = 1e-6
KERNELS = ("era", "ra", "astar")
KNAME = {"era": "ERA*", "ra": "RA*", "astar": "A*", "era_cc": "ERA* cc", "astar_cc": "A* cc"}
CC_KERNELS = ("era_cc", "astar_cc")  # corner cutting on: the rule of the corner-cutting peers
MOVINGAI = REPO.parent / "shared" / "benchmarks" / "movingai"
CLOCK = time.thread_time  # per-query timer (--clock): this thread's CPU time, or time.perf_counter

# ---------------------------------------------------------------------------------------
# the paper's numbers (Tables 1, 2 and 4 of era-star-paper.tex; MATLAB R2012a, i7 2.4 GHz)
PAPER = {
    "100x100":   dict(opt_ra=79.6, opt_era=81.9, len_astar=60.4, t_astar=0.23, t_ra=0.06, t_era=0.03),
    "500x500":   dict(opt_ra=85.0, opt_era=86.0, len_astar=284.8, t_astar=3.71, t_ra=1.15, t_era=0.51),
    "1000x1000": dict(opt_ra=78.9, opt_era=80.6, len_astar=631.2, t_astar=39.27, t_ra=6.33, t_era=2.71),
    "2000x2000": dict(opt_ra=96.7, opt_era=96.7, len_astar=1086.2, t_astar=113.96, t_ra=24.82, t_era=10.05),
    "mazes":     dict(opt_ra=21.7, opt_era=4.4, len_astar=1479.1, t_astar=113.0, t_ra=11.04, t_era=4.65),
    "rooms":     dict(opt_ra=25.0, opt_era=23.3, len_astar=317.1, t_astar=17.76, t_ra=2.87, t_era=1.3),
    "games":     dict(opt_ra=47.2, opt_era=46.7, len_astar=375.8, t_astar=29.97, t_ra=3.5, t_era=2.01),
    "paper set": dict(opt_ra=62.9, opt_era=61.1, len_astar=490.3, t_astar=31.35, t_ra=4.12, t_era=1.83),
}
PAPER_EXTRA = dict(era_mean=2.3, era_max=10.4, ra_mean=1.7, ra_max=10.7)  # Table 3, % over non-optimal
for _v in PAPER.values():
    _v["ra_over_era"] = _v["t_ra"] / _v["t_era"]
    _v["astar_over_era"] = _v["t_astar"] / _v["t_era"]

CATEGORY_ORDER = ["100x100", "500x500", "1000x1000", "2000x2000", "mazes", "rooms", "games",
                  "random512", "streets"]
RANDOM_CATS = CATEGORY_ORDER[:4]
PAPER_SET = RANDOM_CATS + ["mazes", "rooms", "games"]
MOVINGAI_CATS = ["mazes", "rooms", "games", "random512", "streets"]

# ---------------------------------------------------------------------------------------
# random rectangular-obstacle maps


def random_rect_map(size: int, density: float, max_side: int, rng: np.random.Generator) -> np.ndarray:
    """size x size blocked mask: axis-aligned rectangles with sides uniform in [1, max_side]
    (independently, so aspect ratios vary) dropped at random until `density` of the cells
    are covered."""
    blocked = np.zeros((size, size), dtype=bool)
    target = density * size * size
    covered = 0
    while covered < target:
        batch = max(1, int((target - covered) / ((max_side + 1) ** 2 / 4)) // 2 + 1)
        hs = rng.integers(1, max_side + 1, batch)
        ws = rng.integers(1, max_side + 1, batch)
        rs = rng.integers(0, size, batch)
        cs = rng.integers(0, size, batch)
        for h, w, r, c in zip(hs, ws, rs, cs):
            blocked[r:r + h, c:c + w] = True
        covered = int(blocked.sum())
    return blocked


def random_pairs(mask: np.ndarray, n: int, rng: np.random.Generator) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """`n` (start, goal) pairs of distinct cells drawn uniformly from `mask`."""
    cells = np.argwhere(mask)
    out = []
    while len(out) < n:
        i, j = rng.integers(len(cells), size=2)
        if i != j:
            out.append((tuple(int(v) for v in cells[i]), tuple(int(v) for v in cells[j])))
    return out


# ---------------------------------------------------------------------------------------
# the "ceiling": a plain Numba BFS, 8 moves, no corner cutting, stops when the goal is popped

def _make_bfs():
    from numba import njit

    @njit(cache=True, nogil=True)
    def bfs(blocked, ncols, start, goal, stamp, gen, queue):
        off = np.array([1, ncols + 1, ncols, ncols - 1, -1, -ncols - 1, -ncols, -ncols + 1])
        head = 0
        tail = 1
        queue[0] = start
        stamp[start] = gen
        while head < tail:
            v = queue[head]
            head += 1
            if v == goal:
                return head
            for k in range(8):
                n = v + off[k]
                if blocked[n] or stamp[n] == gen:
                    continue
                if k & 1:  # diagonal: both orthogonal neighbours must be free
                    if blocked[v + off[(k + 1) & 7]] or blocked[v + off[(k - 1) & 7]]:
                        continue
                stamp[n] = gen
                queue[tail] = n
                tail += 1
        return head

    return bfs


class BFSCeiling:
    name = "numba BFS"

    def __init__(self):
        self._bfs = _make_bfs()

    def prepare(self, blocked):
        R, C = blocked.shape
        pad = np.ones((R + 2, C + 2), dtype=np.uint8)
        pad[1:-1, 1:-1] = blocked
        self.ncols = C + 2
        self.flat = pad.reshape(-1)
        self.stamp = np.zeros(self.flat.size, dtype=np.int32)
        self.queue = np.empty(self.flat.size, dtype=np.int64)
        self.gen = 0
        g = np.zeros((3, 3), dtype=bool)  # compile / warm on a tiny grid first
        if not hasattr(self, "_warm"):
            self._warm = True
            p = np.ones((5, 5), dtype=np.uint8)
            p[1:-1, 1:-1] = g
            self._bfs(p.reshape(-1), 5, 6, 18, np.zeros(25, np.int32), 1, np.empty(25, np.int64))

    def run(self, s, g):
        self.gen += 1
        a = (s[0] + 1) * self.ncols + s[1] + 1
        b = (g[0] + 1) * self.ncols + g[1] + 1
        return int(self._bfs(self.flat, self.ncols, a, b, self.stamp, self.gen, self.queue))


# ---------------------------------------------------------------------------------------
# peers: prepare(blocked) once per map, query(s, g) -> cells (timed), cells as (n, 2) rows/cols

class Peer:
    name = "?"
    model = ""
    cuts_corners = True  # compared with ERA* cc (corner cutting on) if True, else with ERA*

    def prepare(self, blocked):
        raise NotImplementedError

    def query(self, s, g):
        raise NotImplementedError

    @staticmethod
    def cells(s, out):
        """The peer's path as (n, 2) cells from s (most peers include s in their output)."""
        return np.asarray(out, dtype=np.int64).reshape(-1, 2)


class TcodAStar(Peer):
    name = "tcod AStar"
    model = ("libtcod's classic A* (tcod.path.AStar, cost array 1/0, diagonal=1.41421356); "
             "it cuts corners: a diagonal move is allowed whatever the two orthogonal cells are")

    def __init__(self):
        import tcod.path
        self.tp = tcod.path

    def prepare(self, blocked):
        self.astar = self.tp.AStar((~blocked).astype(np.int8), diagonal=1.41421356)

    def query(self, s, g):
        return self.astar.get_path(s[0], s[1], g[0], g[1])

    @staticmethod
    def cells(s, out):
        return np.array([s] + list(out), dtype=np.int64).reshape(-1, 2)


class TcodCustomGraph(Peer):
    name = "tcod CustomGraph"
    cuts_corners = False
    ORTH, DIAG = 5741, 8119  # integer edge costs; 8119/5741 = sqrt(2) * (1 - 7.6e-9)
    model = ("tcod.path.Pathfinder over a CustomGraph: 8 add_edge rules, each diagonal with a "
             "condition array = both orthogonal neighbours free (no corner cutting), integer "
             "costs 5741/8119, set_heuristic(5741, 8119) so it runs A*; per query "
             "clear() + add_root() + path_to() on one Pathfinder per map")

    def __init__(self):
        import tcod.path
        self.tp = tcod.path

    def prepare(self, blocked):
        free = ~blocked
        R, C = free.shape
        P = np.pad(free, 1)
        cost = free.astype(np.int8)
        g = self.tp.CustomGraph((R, C))
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                if dr == 0 and dc == 0:
                    continue
                if dr and dc:
                    cond = P[1 + dr:1 + dr + R, 1:1 + C] & P[1:1 + R, 1 + dc:1 + dc + C]
                    g.add_edge((dr, dc), self.DIAG, cost=cost, condition=cond.astype(np.int8))
                else:
                    g.add_edge((dr, dc), self.ORTH, cost=cost)
        g.set_heuristic(cardinal=self.ORTH, diagonal=self.DIAG)
        self.graph = g
        self.pf = self.tp.Pathfinder(g)

    def query(self, s, g):
        self.pf.clear()
        self.pf.add_root(s)
        return self.pf.path_to(g)


class PyAStar2D(Peer):
    name = "pyastar2d"
    model = ("pyastar2d.astar_path(weights, s, g, allow_diagonal=True), weights 1 / inf; "
             "in its model a diagonal move costs the target weight, i.e. 1 like an orthogonal one "
             "(Chebyshev metric), and corners are cut")

    def __init__(self):
        import pyastar2d
        self.pa = pyastar2d

    def prepare(self, blocked):
        self.w = np.where(blocked, np.inf, 1.0).astype(np.float32)

    def query(self, s, g):
        return self.pa.astar_path(self.w, s, g, allow_diagonal=True)


class SkimageMCP(Peer):
    name = "skimage MCP"
    model = ("skimage.graph.MCP_Geometric(costs 1 / inf, fully_connected=True), "
             "find_costs([s], [g]) + traceback(g), one MCP object per map; octile costs "
             "(diagonal sqrt(2) * mean of the two cell costs), corners are cut; it is a "
             "Dijkstra (no heuristic) that stops when the goal is settled")

    def __init__(self):
        from skimage.graph import MCP_Geometric
        self.cls = MCP_Geometric

    def prepare(self, blocked):
        self.m = self.cls(np.where(blocked, np.inf, 1.0), fully_connected=True)

    def query(self, s, g):
        self.m.find_costs([s], [g])
        return self.m.traceback(g)


class NanoAStar(Peer):
    name = "nano-astar"
    cuts_corners = False
    model = ("nano_astar.astar(grid uint8 0/1, s, g, heuristic='octile', diagonal=True): C++ A* "
             "(nanobind), 8 moves, diagonal sqrt(2), no corner cutting: our problem (in the "
             "project's [bench] extra)")

    def __init__(self):
        import nano_astar
        self.na = nano_astar

    def prepare(self, blocked):
        self.grid = np.ascontiguousarray(blocked, dtype=np.uint8)

    def query(self, s, g):
        out = self.na.astar(self.grid, s, g, heuristic="octile", diagonal=True)
        return None if out is None else out[0]

    @staticmethod
    def cells(s, out):
        return None if out is None else np.asarray(out, dtype=np.int64).reshape(-1, 2)


PEER_CLASSES = [TcodAStar, TcodCustomGraph, NanoAStar, PyAStar2D, SkimageMCP]


def load_peers(names: set[str] | None):
    peers, notes = [], []
    for cls in PEER_CLASSES:
        if names is not None and cls.name not in names:
            continue
        try:
            peers.append(cls())
        except ImportError as e:
            notes.append(f"{cls.name}: skipped, not installed ({e})")
    return peers, notes


def check_path(cells: np.ndarray, blocked: np.ndarray, s, g) -> dict:
    """Octile length, corner cuts and validity of a returned cell sequence."""
    if cells is None or len(cells) == 0:
        return dict(ok=False, length=float("nan"), cuts=0, why="no path")
    why = ""
    if tuple(cells[0]) != tuple(s) or tuple(cells[-1]) != tuple(g):
        why = "wrong endpoints"
    if blocked[cells[:, 0], cells[:, 1]].any():
        why = why or "blocked cell"
    d = np.diff(cells, axis=0)
    ad = np.abs(d)
    if (ad.max(initial=0) > 1) or ((ad.sum(axis=1) == 0).any()):
        why = why or "not a king move"
    diag = (ad[:, 0] == 1) & (ad[:, 1] == 1)
    src = cells[:-1][diag]
    dd = d[diag]
    cuts = 0
    if len(src):
        cuts = int(np.count_nonzero(blocked[src[:, 0] + dd[:, 0], src[:, 1]]
                                    | blocked[src[:, 0], src[:, 1] + dd[:, 1]]))
    length = float(np.count_nonzero(ad.sum(axis=1) == 1) + SQRT2 * np.count_nonzero(diag))
    return dict(ok=not why, length=length, cuts=cuts, why=why)


# ---------------------------------------------------------------------------------------
# the benchmark set


def build_maps(args, rng_master):
    """List of dicts: name, category, blocked, pairs [(s, g, ref or None)], pair_source."""
    maps = []
    if args.quick:
        sizes = [100, 500]
        variants = [(0.2, 1 / 25), (0.3, 1 / 8)]
    else:
        sizes = args.sizes
        variants = [(d, f) for d in (0.1, 0.2, 0.3) for f in (1 / 25, 1 / 8)]
    for size in sizes:
        vs = variants if (args.quick or size < 2000 or not args.half_2000) else variants[::2]
        for k, (dens, frac) in enumerate(vs):
            seed = int(rng_master.integers(2**31))
            rng = np.random.default_rng(seed)
            max_side = max(2, int(round(size * frac)))
            blocked = random_rect_map(size, dens, max_side, rng)
            comp = mai.largest_component(blocked)
            pairs = [(s, g, None) for s, g in random_pairs(comp, args.pairs, rng)]
            maps.append(dict(name=f"rect{size}-d{int(dens * 100)}-s{max_side}-{k}", category=f"{size}x{size}",
                             blocked=blocked, pairs=pairs, seed=seed,
                             pair_source="uniform random pairs in the largest 4-connected component",
                             coverage=float(blocked.mean()), largest_component=float(comp.mean())))
    if args.no_movingai:
        return maps, None
    if not MOVINGAI.is_dir():
        return maps, f"MovingAI maps not found at {MOVINGAI}: skipped that part"
    found = mai.find_maps(MOVINGAI)
    names = list(found)
    if args.quick:
        names = [n for n in ("maze512-4-0", "32room_000", "den312d", "lak303d", "Paris_0_256") if n in found]
    for name in names:
        mpath, spath = found[name]
        blocked = mai.read_map(mpath)
        rng = np.random.default_rng(int(rng_master.integers(2**31)))
        if spath is not None:
            sc = mai.pick_scenarios(mai.read_scen(spath), args.pairs, rng)
            pairs = [(s.start, s.goal, s.optimal) for s in sc]
            src = f"{len(sc)} .scen problems, one per bucket, buckets evenly spread (length-0 skipped)"
            tol = mai.scen_tolerance(name)
        else:
            comp = mai.largest_component(blocked)
            pairs = [(s, g, None) for s, g in random_pairs(comp, args.pairs, rng)]
            src, tol = "random pairs in the largest component (no .scen)", None
        maps.append(dict(name=name, category=mai.category(name), blocked=blocked, pairs=pairs,
                         pair_source=src, scen_tol=tol, coverage=float(blocked.mean())))
    return maps, None


# ---------------------------------------------------------------------------------------
# running


def run_map(m, peers, bfs, peer_pairs, repeat):
    blocked = m["blocked"]
    searcher = Searcher(blocked, corner_cutting=False)
    searcher_cc = Searcher(blocked, corner_cutting=True)
    bfs.prepare(blocked)
    for p in peers:
        p.prepare(blocked)
    recs = []
    gc.collect()
    gc.disable()
    try:
        for i, (s, g, ref) in enumerate(m["pairs"]):
            rec = dict(category=m["category"], map=m["name"], pair=i, start=list(s), goal=list(g), ref=ref)
            # rotate the kernel order per pair, so no kernel always runs first (cold cache)
            names = KERNELS + CC_KERNELS
            for name in names[i % 5:] + names[:i % 5]:
                srch, alg = (searcher_cc, name[:-3]) if name in CC_KERNELS else (searcher, name)
                best = math.inf
                for _ in range(repeat):
                    t0 = CLOCK()
                    path = srch.find(s, g, algorithm=alg)
                    dt = CLOCK() - t0
                    best = min(best, dt)
                rec[name] = dict(t=best, len=path.length if path.found else float("nan"),
                                 exp=path.expanded, found=path.found)
            t0 = CLOCK()
            visited = bfs.run(s, g)
            rec["bfs"] = dict(t=CLOCK() - t0, visited=visited)
            if i < peer_pairs:
                for p in peers:
                    t0 = CLOCK()
                    out = p.query(s, g)
                    dt = CLOCK() - t0
                    chk = check_path(p.cells(s, out), blocked, s, g)
                    rec[p.name] = dict(t=dt, len=chk["length"], cuts=chk["cuts"], ok=chk["ok"], why=chk["why"],
                                       ref="era_cc" if p.cuts_corners else "era")
            recs.append(rec)
    finally:
        gc.enable()
    return recs


# ---------------------------------------------------------------------------------------
# statistics


def _med(x):
    return statistics.median(x) if x else float("nan")


def _mean(x):
    return statistics.fmean(x) if x else float("nan")


def summarize(recs, peer_names):
    out = dict(queries=len(recs), maps=len({r["map"] for r in recs}))
    a = [r["astar"]["len"] for r in recs]
    out["astar_len_mean"] = _mean(a)
    refs = [(r["astar"]["len"], r["ref"], r["map"]) for r in recs if r["ref"] is not None]
    if refs:
        errs = [abs(x - y) for x, y, _ in refs]
        out["astar_vs_scen_maxdiff"] = max(errs)
        out["astar_vs_scen_bad"] = sum(abs(x - y) > mai.scen_tolerance(mp) for x, y, mp in refs)
    for alg in KERNELS + CC_KERNELS:
        ts = [r[alg]["t"] for r in recs]
        ex = [r[alg]["exp"] for r in recs]
        d = dict(t_med=_med(ts), t_mean=_mean(ts), t_sum=sum(ts), exp_sum=sum(ex),
                 exp_per_s=sum(ex) / sum(ts) if ts else float("nan"), exp_med=_med(ex))
        if alg in ("era", "ra"):
            extra = [(r[alg]["len"] - r["astar"]["len"]) / r["astar"]["len"] * 100 for r in recs
                     if abs(r[alg]["len"] - r["astar"]["len"]) >= OPT_TOL]
            d["opt_pct"] = 100.0 * (len(recs) - len(extra)) / len(recs) if recs else float("nan")
            d["extra_mean"] = _mean(extra)
            d["extra_max"] = max(extra) if extra else float("nan")
            d["n_nonopt"] = len(extra)
        out[alg] = d
    out["era_eq_ra_pct"] = 100.0 * sum(abs(r["era"]["len"] - r["ra"]["len"]) < OPT_TOL for r in recs) / max(1, len(recs))
    e, ra, aa = out["era"], out["ra"], out["astar"]
    out["ra_over_era_med"] = ra["t_med"] / e["t_med"]
    out["ra_over_era_sum"] = ra["t_sum"] / e["t_sum"]
    out["astar_over_era_med"] = aa["t_med"] / e["t_med"]
    out["astar_over_era_sum"] = aa["t_sum"] / e["t_sum"]
    out["ra_era_faster_pct"] = 100.0 * sum(r["era"]["t"] < r["ra"]["t"] for r in recs) / max(1, len(recs))
    bt = [r["bfs"]["t"] for r in recs]
    out["bfs"] = dict(t_med=_med(bt), visited_per_s=sum(r["bfs"]["visited"] for r in recs) / sum(bt) if bt else float("nan"))
    out["peers"] = {}
    for pn in peer_names:
        sub = [r for r in recs if pn in r]
        if not sub:
            continue
        pt = [r[pn]["t"] for r in sub]
        ref = sub[0][pn]["ref"]  # ERA* under the peer's rule: "era_cc" (corners cut) or "era"
        et = [r[ref]["t"] for r in sub]
        aref = "astar_cc" if ref == "era_cc" else "astar"
        ratios = [x / y for x, y in zip(pt, et)]
        lens = [(r[pn]["len"] - r[aref]["len"]) / r[aref]["len"] * 100 for r in sub if r[pn]["ok"]]
        out["peers"][pn] = dict(
            queries=len(sub), t_med=_med(pt), t_mean=_mean(pt), rule="cc on" if ref == "era_cc" else "cc off",
            ge10x_pct=100.0 * sum(x >= 10 for x in ratios) / len(ratios),
            over_era_med=_med(pt) / _med(et), over_era_sum=sum(pt) / sum(et),
            over_era_per_query_med=_med(ratios),
            ge5x_pct=100.0 * sum(x >= 5 for x in ratios) / len(ratios),
            len_vs_astar_mean=_mean(lens), len_vs_astar_min=min(lens) if lens else float("nan"),
            len_vs_astar_max=max(lens) if lens else float("nan"),
            eq_astar_pct=100.0 * sum(abs(r[pn]["len"] - r[aref]["len"]) < OPT_TOL for r in sub) / len(sub),
            cut_paths_pct=100.0 * sum(r[pn]["cuts"] > 0 for r in sub) / len(sub),
            cuts_total=sum(r[pn]["cuts"] for r in sub),
            invalid=sum(not r[pn]["ok"] for r in sub),
        )
    return out


def groups(recs):
    cats = [c for c in CATEGORY_ORDER if any(r["category"] == c for r in recs)]
    g = {c: [r for r in recs if r["category"] == c] for c in cats}
    ps = [r for r in recs if r["category"] in PAPER_SET]
    if ps:
        g["paper set"] = ps
    mv = [r for r in recs if r["category"] in MOVINGAI_CATS]
    if mv:
        g["MovingAI all"] = mv
    g["all"] = recs
    return g


# ---------------------------------------------------------------------------------------
# tables


def fmt(x, spec=".1f", na="-"):
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return na
    return format(x, spec)


def render(headers, rows, md=False):
    if md:
        lines = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in headers) + "|"]
        lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
        return "\n".join(lines)
    w = [max(len(str(h)), *(len(str(r[i])) for r in rows)) if rows else len(h) for i, h in enumerate(headers)]
    line = lambda cells: "  ".join(str(c).rjust(w[i]) if i else str(c).ljust(w[i]) for i, c in enumerate(cells))  # noqa: E731
    return "\n".join([line(headers), "  ".join("-" * x for x in w)] + [line(r) for r in rows])


def make_tables(summ, peer_names):
    T = []
    P = lambda c, k: PAPER.get(c, {}).get(k)  # noqa: E731
    rows = []
    for c, s in summ.items():
        rows.append([c, s["maps"], s["queries"], fmt(s["astar_len_mean"]), fmt(P(c, "len_astar")),
                     fmt(s["era"]["opt_pct"]), fmt(P(c, "opt_era")), fmt(s["ra"]["opt_pct"]), fmt(P(c, "opt_ra")),
                     f'{fmt(s["era"]["extra_mean"], ".2f")} / {fmt(s["era"]["extra_max"], ".2f")}',
                     f'{fmt(s["ra"]["extra_mean"], ".2f")} / {fmt(s["ra"]["extra_max"], ".2f")}',
                     fmt(s["era_eq_ra_pct"]),
                     fmt(s.get("astar_vs_scen_maxdiff"), ".1e") + (f' ({s["astar_vs_scen_bad"]} bad)' if s.get("astar_vs_scen_bad") else "")])
    T.append(("Path quality (optimal = within 1e-6 of our A*; extra length over non-optimal paths)",
              ["category", "maps", "queries", "A* len", "paper", "ERA* %opt", "paper", "RA* %opt", "paper",
               "ERA* extra mean/max %", "RA* extra mean/max %", "ERA*=RA* %", "A* vs .scen max abs diff"], rows))
    rows = []
    for c, s in summ.items():
        rows.append([c] + [fmt(s[a]["t_med"] * 1e3, ".3f") for a in KERNELS]
                    + [fmt(s[a]["t_mean"] * 1e3, ".3f") for a in KERNELS]
                    + [fmt(P(c, "t_era"), ".2f"), fmt(P(c, "t_ra"), ".2f"), fmt(P(c, "t_astar"), ".2f")])
    T.append(("Time per query (ms; paper: mean seconds, MATLAB)",
              ["category", "ERA* med", "RA* med", "A* med", "ERA* mean", "RA* mean", "A* mean",
               "paper ERA* s", "paper RA* s", "paper A* s"], rows))
    rows = []
    for c, s in summ.items():
        rows.append([c, fmt(s["ra_over_era_med"], ".2f"), fmt(s["ra_over_era_sum"], ".2f"), fmt(P(c, "ra_over_era"), ".2f"),
                     fmt(s["astar_over_era_med"], ".2f"), fmt(s["astar_over_era_sum"], ".2f"), fmt(P(c, "astar_over_era"), ".2f"),
                     fmt(s["ra_era_faster_pct"], ".0f"),
                     fmt(s["era"]["exp_per_s"] / 1e6, ".1f"), fmt(s["ra"]["exp_per_s"] / 1e6, ".1f"),
                     fmt(s["astar"]["exp_per_s"] / 1e6, ".1f"), fmt(s["era_cc"]["exp_per_s"] / 1e6, ".1f"),
                     fmt(s["astar_cc"]["exp_per_s"] / 1e6, ".1f"), fmt(s["bfs"]["visited_per_s"] / 1e6, ".1f")])
    T.append(("Speed-ups (med = ratio of median times, sum = ratio of summed times = ratio of means) and throughput (M expansions/s = sum expanded / sum time; cc = corner cutting on, the others off)",
              ["category", "RA*/ERA* med", "sum", "paper", "A*/ERA* med", "sum", "paper", "ERA* faster than RA* %",
               "ERA* Mexp/s", "RA* Mexp/s", "A* Mexp/s", "ERA* cc Mexp/s", "A* cc Mexp/s", "BFS Mcells/s"], rows))
    rows = []
    for c, s in summ.items():
        for pn in peer_names:
            p = s["peers"].get(pn)
            if not p:
                continue
            rows.append([c, pn, p["rule"], p["queries"], fmt(p["t_med"] * 1e3, ".3f"), fmt(p["over_era_med"], ".2f"),
                         fmt(p["over_era_sum"], ".2f"), fmt(p["over_era_per_query_med"], ".2f"), fmt(p["ge5x_pct"], ".0f"),
                         fmt(p["ge10x_pct"], ".0f"),
                         f'{fmt(p["len_vs_astar_mean"], "+.2f")} [{fmt(p["len_vs_astar_min"], "+.2f")}, {fmt(p["len_vs_astar_max"], "+.2f")}]',
                         fmt(p["eq_astar_pct"], ".0f"), fmt(p["cut_paths_pct"], ".0f"), p["cuts_total"], p["invalid"]])
    T.append(("Peers on the same pairs, each against ERA* under its own rule (rule cc on: vs ERA* and A* with corner cutting; "
              "cc off: vs ERA* and A* without). x ERA* = peer time / ERA* time; length re-measured with octile costs, vs our A* under the same rule",
              ["category", "peer", "rule", "queries", "med ms", "x ERA* med", "x ERA* sum", "x ERA* per-query med",
               "queries >=5x %", "queries >=10x %", "len vs A* % mean [min, max]", "=A* %", "paths cutting corners %", "corner cuts", "invalid"], rows))
    return T


def targets_block(summ):
    lines = []
    mv = summ.get("MovingAI all")
    if mv is None:
        return "MovingAI set absent: no target check."
    e = mv["era"]["exp_per_s"] / 1e6
    b = mv["bfs"]["visited_per_s"] / 1e6
    lines.append(f"MovingAI, all {mv['queries']} queries: ERA* {e:.1f} M expansions/s (target >= 40: "
                 f"{'met' if e >= 40 else 'NOT met'}); numba BFS ceiling {b:.1f} M cells/s; ERA*/BFS = {e / b:.2f}")
    for c in CATEGORY_ORDER + ["MovingAI all"]:
        s = summ.get(c)
        if not s:
            continue
        for pn, rule, want in (("tcod AStar", "cc on", 5), ("tcod CustomGraph", "cc off", 10)):
            p = s["peers"].get(pn)
            if not p:
                continue
            lines.append(f"  {c:13s} {pn} / ERA* ({rule} both sides): median-time ratio {p['over_era_med']:.2f}x, "
                         f"per-query median {p['over_era_per_query_med']:.2f}x (target >= {want}x: "
                         f"{'met' if p['over_era_med'] >= want else 'NOT met'})")
    return "\n".join(lines)



# ---------------------------------------------------------------------------------------
# --breakdown: where ERA*'s time per expansion goes, by a ladder of kernels that add one part
# at a time (each timed per node it takes off its queue): plain BFS; BFS with ERA*'s neighbour
# tests and `mark`; + ERA*'s node records and cost counters; the ERA* kernel (+ its bucket
# queue); + the path walk-back; `Searcher.find` (+ the Python entry). Steps 1-3 visit in
# BFS order, so they expand other nodes than ERA*: compare ns per node, not totals.

def _make_ladder():
    from numba import njit
    from era_route import kernels as K

    ix = K._ix
    MS = K.MARK_SHIFT

    @njit(cache=True, nogil=True)
    def bfs_tests(blocked, SR, start, goal, gen, mark, queue):
        """BFS with ERA*'s neighbour tests (all 8 bits at once, then the remaining moves)."""
        delta = np.empty(8, dtype=np.int64)
        for k in range(8):
            delta[k] = K.DR[k] * SR + K.DC[k]
        mark0 = np.int32(gen << MS)
        head = 0
        tail = 1
        queue[0] = start
        mark[ix(start)] = mark0
        while head < tail:
            node = queue[ix(head)]
            head += 1
            if node == goal:
                return head
            moves = 0
            for k in range(8):
                moves |= (1 - np.int64(blocked[ix(node + delta[k])])) << k
            moves = K._no_corner_cutting(moves)
            seen = 0
            for k in range(8):
                seen |= np.int64((mark[ix(node + delta[k])] >> MS) == gen) << k
            moves &= ~seen
            while moves != 0:
                k = np.int64(K.LOW_BIT[ix(moves)])
                moves &= moves - 1
                n = node + delta[ix(k)]
                mark[ix(n)] = mark0 | (k + 1)
                queue[ix(tail)] = n
                tail += 1
        return head

    @njit(cache=True, nogil=True)
    def bfs_records(blocked, SR, start, goal, gen, mark, rec, queue, inc_p, inc_q):
        """+ ERA*'s node records: the feature code, the increments, the key and its bucket."""
        recf = rec.reshape(-1)
        incp = inc_p.reshape(-1)
        incq = inc_q.reshape(-1)
        inv_sr = 1.0 / SR
        gr = K._div(goal, inv_sr)
        gc = goal - gr * SR
        delta = np.empty(8, dtype=np.int64)
        for k in range(8):
            delta[k] = K.DR[k] * SR + K.DC[k]
        mark0 = np.int32(gen << MS)
        head = 0
        tail = 1
        queue[0] = start
        mark[ix(start)] = mark0
        recf[ix(start * 4 + 1)] = 0
        recf[ix(start * 4 + 2)] = 0
        recf[ix(start * 4 + 3)] = 0
        acc = 0
        while head < tail:
            node = queue[ix(head)]
            head += 1
            if node == goal:
                return head + (acc & 0)
            r = K._div(node, inv_sr)
            c = node - r * SR
            np_ = recf[ix(node * 4 + 1)]
            nq = recf[ix(node * 4 + 2)]
            nv = recf[ix(node * 4 + 3)]
            code = K._era_code(gc - c, gr - r)
            moves = 0
            for k in range(8):
                moves |= (1 - np.int64(blocked[ix(node + delta[k])])) << k
            moves = K._no_corner_cutting(moves)
            seen = 0
            for k in range(8):
                seen |= np.int64((mark[ix(node + delta[k])] >> MS) == gen) << k
            moves &= ~seen
            while moves != 0:
                k = np.int64(K.LOW_BIT[ix(moves)])
                moves &= moves - 1
                n = node + delta[ix(k)]
                p2 = np_ + incp[ix(code * 8 + k)]
                q2 = nq + incq[ix(code * 8 + k)]
                acc += K._bucket(K._key(p2, q2, nv, 1.0), K.BUCKET_SCALE)
                mark[ix(n)] = mark0 | (k + 1)
                recf[ix(n * 4 + 1)] = p2
                recf[ix(n * 4 + 2)] = q2
                recf[ix(n * 4 + 3)] = nv
                recf[ix(n * 4)] = -1
                queue[ix(tail)] = n
                tail += 1
        return head + (acc & 0)

    return bfs_tests, bfs_records


def breakdown(maps, repeat=3, before=None):
    """ns per node of each step of the ladder over the MovingAI queries (min of `repeat`
    CPU-time runs per query, the steps interleaved per query). `before`: a git revision whose
    ERA* kernel is timed too, as a last step interleaved with the others (`--versus`)."""
    from era_route import kernels as K
    bfs_tests, bfs_records = _make_ladder()
    bfs = BFSCeiling()
    steps = ["plain BFS", "+ ERA*'s neighbour tests, mark", "+ node records, cost counters",
             "ERA* kernel (+ bucket queue)", "+ path walk-back", "Searcher.find (+ Python entry)"]
    OK = None
    if before is not None:
        OK = load_kernels_at(before)
        steps.append(f"ERA* kernel of {before} (before)")
    T = dict.fromkeys(steps, 0.0)
    N = dict.fromkeys(steps, 0)
    clock = time.thread_time
    for m in maps:
        if m["category"] not in MOVINGAI_CATS:
            continue
        blocked = m["blocked"]
        srch = Searcher(blocked)
        bfs.prepare(blocked)
        queue = np.empty(srch._mark.size, dtype=np.int64)
        head, tail, tkey, gmask, prv, kern = srch._query_state(K.ALG_ERA)
        if OK is not None:
            nb = head.shape[0]
            old_q = (np.full(nb, -1, dtype=np.int32), np.full(nb, -1, dtype=np.int32),
                     np.empty(nb, dtype=np.float64), np.zeros(nb >> K.GROUP_SHIFT, dtype=np.uint64))
        SR = int(srch.padded_shape[2])
        warm = True
        gc.disable()
        try:
            for s, g, _ref in m["pairs"]:
                fs, fg = srch._fast_flat(s), srch._fast_flat(g)
                starts = np.array([fs], dtype=np.int64)
                best = dict.fromkeys(steps, math.inf)
                cnt = {}
                for _ in range(repeat + warm):
                    t0 = clock()
                    cnt[steps[0]] = bfs.run(s, g)
                    t1 = clock()
                    srch._gen += 1
                    cnt[steps[1]] = bfs_tests(srch._flat_blocked, SR, fs, fg, srch._gen, srch._mark, queue)
                    t2 = clock()
                    srch._gen += 1
                    cnt[steps[2]] = bfs_records(srch._flat_blocked, SR, fs, fg, srch._gen, srch._mark, srch._rec, queue,
                                                K.INC_P_CODE, K.INC_Q_CODE)
                    t3 = clock()
                    srch._gen += 1
                    cnt[steps[3]] = kern(srch._flat_blocked, srch._no_forbidden, srch.padded_shape, False, 1.0, starts, fg, 0,
                                         srch._gen, srch._mark, srch._rec, prv, head, tail, tkey, gmask,
                                         K.INC_P_CODE, K.INC_Q_CODE, K.LOW_BIT)[1]
                    t4 = clock()
                    K.path_cells(srch._mark, fg, srch.padded_shape, 2)
                    t5 = clock()
                    cnt[steps[4]] = cnt[steps[5]] = srch.find(s, g).expanded
                    t6 = clock()
                    t6b = t7 = t6
                    if OK is not None:
                        srch._gen += 1
                        t6b = clock()
                        r = OK.SEARCH[OK.ALG_ERA](srch._flat_blocked, srch._no_forbidden, srch.padded_shape, False, 1.0,
                                                  starts, fg, 0, srch._gen, srch._mark, srch._rec, prv, *old_q,
                                                  OK.INC_P_CODE, OK.INC_Q_CODE, OK.LOW_BIT)
                        t7 = clock()
                        cnt[steps[6]] = r[1]
                        if r[1] != cnt[steps[3]]:
                            raise AssertionError(f"{before}'s ERA* expands {r[1]} nodes, ours {cnt[steps[3]]}")
                    if warm:
                        warm = False
                        continue
                    for st, dt in zip(steps, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t3, t6 - t5, t7 - t6b)):
                        best[st] = min(best[st], dt)
                for st in steps:
                    T[st] += best[st]
                    N[st] += cnt[st]
        finally:
            gc.enable()
    rows = []
    prev = None
    for st in steps:
        ns = T[st] / N[st] * 1e9
        if st == steps[-1] and OK is not None:
            prev = T[steps[3]] / N[steps[3]] * 1e9  # against our ERA* kernel
        rows.append([st, N[st], fmt(T[st], ".3f"), fmt(N[st] / T[st] / 1e6, ".1f"), fmt(ns, ".1f"),
                     "" if prev is None else fmt(ns - prev, "+.1f")])
        prev = ns
    return ("Where ERA*'s time goes: MovingAI queries, CPU time (min of %d per query), ns per node taken off the queue" % repeat,
            ["step", "nodes", "s", "M nodes/s", "ns/node", "added"], rows)



# ---------------------------------------------------------------------------------------
# the weighted search with unit costs against the unit-cost A* (same optimum, other queue)

# ---------------------------------------------------------------------------------------
# --versus REV: this tree's ERA*/RA* kernels against those of git revision REV, interleaved per
# query on the same grids and state, with identical results required

def load_kernels_at(rev: str):
    """era_route/kernels.py (and tables.py) of git revision `rev`, imported as a package of
    its own from a temporary folder (read with `git show`: nothing is downloaded)."""
    import atexit
    import importlib
    import shutil
    import subprocess
    import tempfile
    root = Path(tempfile.mkdtemp(prefix="era_kernels_"))
    atexit.register(shutil.rmtree, root, True)  # the folder (and numba's cache in it) goes at exit
    pkg = root / "era_kernels_before"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    for f in ("kernels.py", "tables.py"):
        src = subprocess.run(["git", "-C", str(REPO), "show", f"{rev}:era_route/{f}"], check=True,
                             capture_output=True, text=True).stdout
        (pkg / f).write_text(src)
    sys.path.insert(0, str(root))
    try:
        return importlib.import_module("era_kernels_before.kernels")
    finally:
        sys.path.pop(0)


def versus(maps, rev: str, repeat=3):
    """Per category: Mexp/s of `rev`'s kernels and of ours (CPU time of the kernel call, min of
    `repeat` per query, the two interleaved), for ERA* and RA* without corner cutting and ERA*
    with it; raises if any status, expansion count, push count or path differs."""
    from era_route import kernels as K
    OK = load_kernels_at(rev)
    clock = time.thread_time
    runs = [("ERA*", K.ALG_ERA, False), ("RA*", K.ALG_RA, False), ("ERA* cc", K.ALG_ERA, True)]
    acc = {}  # (category, run) -> [t_before, t_after, expansions, queries, [per-query ratios]]
    for m in maps:
        for rname, alg, cc in runs:
            srch = Searcher(m["blocked"], corner_cutting=cc)
            head, tail, tkey, gmask, prv, kern = srch._query_state(alg)
            nb = head.shape[0]
            old_state = (np.full(nb, -1, dtype=np.int32), np.full(nb, -1, dtype=np.int32),
                         np.empty(nb, dtype=np.float64), np.zeros(nb >> K.GROUP_SHIFT, dtype=np.uint64))
            kold = OK.SEARCH[alg]
            args_new = (prv, head, tail, tkey, gmask, K.INC_P_CODE, K.INC_Q_CODE, K.LOW_BIT)
            args_old = (prv,) + old_state + (OK.INC_P_CODE, OK.INC_Q_CODE, OK.LOW_BIT)
            gc.disable()
            try:
                for s, g, _ref in m["pairs"]:
                    fs, fg = srch._fast_flat(s), srch._fast_flat(g)
                    starts = np.array([fs], dtype=np.int64)
                    best = [math.inf, math.inf]
                    res = []
                    for rep in range(repeat + 1):  # the first round warms up and checks
                        for j, (kf, extra) in enumerate(((kold, args_old), (kern, args_new))):
                            srch._next_gen()
                            t0 = clock()
                            r = kf(srch._flat_blocked, srch._no_forbidden, srch.padded_shape, cc, 1.0, starts, fg, 0,
                                   srch._gen, srch._mark, srch._rec, *extra)
                            dt = clock() - t0
                            if rep == 0:
                                cells = K.path_cells(srch._mark, fg, srch.padded_shape, 2)[0] if r[0] == K.FOUND else None
                                res.append((tuple(int(x) for x in r), None if cells is None else cells.tobytes()))
                            else:
                                best[j] = min(best[j], dt)
                    if res[0] != res[1]:
                        raise AssertionError(f"{rname} differs from {rev} on {m['name']} {s} -> {g}: "
                                             f"{res[0][0]} against {res[1][0]}")
                    for key in ((m["category"], rname), ("all", rname)):
                        a = acc.setdefault(key, [0.0, 0.0, 0, 0, []])
                        a[0] += best[0]
                        a[1] += best[1]
                        a[2] += res[0][0][1]
                        a[3] += 1
                        a[4].append(best[1] / best[0])
            finally:
                gc.enable()
    rows = []
    cats = [c for c in CATEGORY_ORDER if any(k[0] == c for k in acc)] + ["all"]
    for rname, _a, _c in runs:
        for c in cats:
            a = acc.get((c, rname))
            if not a:
                continue
            rows.append([rname, c, a[3], a[2], fmt(a[2] / a[0] / 1e6, ".1f"), fmt(a[2] / a[1] / 1e6, ".1f"),
                         fmt(a[1] / a[0], ".3f"), fmt(statistics.median(a[4]), ".3f"), "yes"])
    return (f"Kernels of {rev} (before) against this tree's (after), interleaved per query, CPU time of the "
            f"kernel call (min of {repeat}); identical = status, expansions, pushes and path of every query",
            ["search", "category", "queries", "expansions", "Mexp/s before", "Mexp/s after", "time after/before (sums)",
             "median per query", "identical"], rows)


def weighted_timing(maps, repeat=3):
    """Per MovingAI category: A*, weighted A* with unit costs, and the same with a zero
    penalty array (uint8), interleaved per query, min of `repeat` CPU-time runs each."""
    from era_route.search import MoveCosts
    unit = MoveCosts()
    kinds = ("A*", "weighted", "weighted + penalty")
    per = {}
    for m in maps:
        if m["category"] not in MOVINGAI_CATS:
            continue
        blocked = m["blocked"]
        srch = Searcher(blocked)
        zero = np.zeros(blocked.shape, dtype=np.uint8)
        calls = (lambda s, g: srch.find(s, g, algorithm="astar"),
                 lambda s, g: srch.find(s, g, algorithm="weighted", costs=unit),
                 lambda s, g: srch.find(s, g, algorithm="weighted", costs=unit, penalty=zero))
        rows = per.setdefault(m["category"], [])
        gc.disable()
        try:
            for s, g, _ref in m["pairs"]:
                best = [math.inf] * 3
                res = [None] * 3
                for rep in range(repeat + 1):  # the first round warms the caches, untimed
                    for i, call in enumerate(calls):
                        t0 = time.thread_time()
                        r = call(s, g)
                        dt = time.thread_time() - t0
                        if rep:
                            best[i] = min(best[i], dt)
                        res[i] = r
                if not (res[0].found and all(abs(r.cost - res[0].cost) < 1e-9 for r in res)):
                    raise AssertionError(f"weighted cost differs from A* on {m['name']} {s} {g}")
                if res[1].expanded != res[2].expanded:
                    raise AssertionError(f"a zero penalty changed the expansions on {m['name']} {s} {g}")
                rows.append((best, [r.expanded for r in res]))
        finally:
            gc.enable()
    out = []
    for cat in MOVINGAI_CATS + ["all"]:
        rs = [r for c in MOVINGAI_CATS for r in per.get(c, [])] if cat == "all" else per.get(cat, [])
        if not rs:
            continue
        T = [sum(r[0][i] for r in rs) for i in range(3)]
        N = [sum(r[1][i] for r in rs) for i in range(3)]
        out.append([cat, len(rs)] + [fmt(N[i] / T[i] / 1e6, ".1f") for i in range(3)]
                   + [fmt(_med([r[0][1] / r[0][0] for r in rs]), ".2f"), fmt(T[1] / T[0], ".2f"),
                      fmt(_med([r[0][2] / r[0][1] for r in rs]), ".2f"), fmt(N[1] / N[0], ".3f")])
    return ("Weighted A* with unit costs against the unit-cost A* (bucket queue): MovingAI queries, CPU time "
            "(min of %d per query, interleaved), Searcher.find; every cost checked equal" % repeat,
            ["category", "queries"] + [f"{k} Mexp/s" for k in kinds]
            + ["weighted / A*, median per query", "weighted / A*, sums", "+ penalty / weighted, median",
               "expansions weighted / A*"], out)


# ---------------------------------------------------------------------------------------
# one-shot find_path: the first call on a grid (allocates the workspace) and later calls on
# the same array (the cached workspace, the grid copied in), against Searcher.find

FIND_PATH_MAPS = ("maze512-4-0", "32room_000", "random512-10-0", "Berlin_0_512")


def find_path_timing(maps, repeat=3):
    from era_route.search import clear_find_path_cache, find_path
    rows = []
    for m in maps:
        if m["name"] not in FIND_PATH_MAPS:
            continue
        blocked = m["blocked"]
        srch = Searcher(blocked)
        first, later, direct = [], [], []
        gc.disable()
        try:
            for s, g, _ref in m["pairs"]:
                clear_find_path_cache()
                t0 = CLOCK()
                a = find_path(blocked, s, g)
                first.append(CLOCK() - t0)
                bl = bd = math.inf
                for _ in range(repeat):  # interleaved
                    t0 = CLOCK()
                    b = find_path(blocked, s, g)
                    bl = min(bl, CLOCK() - t0)
                    t0 = CLOCK()
                    c = srch.find(s, g)
                    bd = min(bd, CLOCK() - t0)
                if not (a.expanded == b.expanded == c.expanded and np.array_equal(a.cells, c.cells)):
                    raise AssertionError(f"find_path differs from Searcher.find on {m['name']} {s} {g}")
                later.append(bl)
                direct.append(bd)
        finally:
            gc.enable()
        ratios = [x / y for x, y in zip(later, direct)]
        rows.append([m["name"], "x".join(map(str, blocked.shape)), len(first), fmt(_med(first) * 1e3, ".3f"),
                     fmt(_med(later) * 1e3, ".3f"), fmt(_med(direct) * 1e3, ".3f"),
                     fmt(_med(ratios), ".3f"), fmt(sum(later) / sum(direct), ".3f"),
                     fmt(_med([x / y for x, y in zip(first, direct)]), ".2f")])
    clear_find_path_cache()
    return ("One-shot find_path (ERA*) on the same array: first call (builds the workspace) and later calls "
            "(best of %d, interleaved with Searcher.find on the same query), median ms" % repeat,
            ["map", "shape", "queries", "first call", "later calls", "Searcher.find", "later / find, median per query",
             "later / find, sums", "first / find, median"], rows)


# ---------------------------------------------------------------------------------------
# plots


def make_plots(recs, peer_names, out: Path):
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return ["matplotlib not installed: no plots"]
    files = []
    ok = [r for r in recs if r["astar"]["len"] > 0]
    algs = [(KNAME[a], [r[a]["t"] / r["astar"]["len"] * 1e6 for r in ok]) for a in KERNELS]
    algs += [(pn, [r[pn]["t"] / r["astar"]["len"] * 1e6 for r in ok if pn in r]) for pn in peer_names]
    algs.append(("numba BFS", [r["bfs"]["t"] / r["astar"]["len"] * 1e6 for r in ok]))
    algs = [(n, v) for n, v in algs if v]
    fig, ax = plt.subplots(1, 2, figsize=(13, 5), gridspec_kw=dict(width_ratios=[3, 1]))
    ax[0].boxplot([v for _, v in algs], showfliers=True, flierprops=dict(markersize=2))
    ax[0].set_xticks(range(1, len(algs) + 1), [n for n, _ in algs], rotation=20)
    ax[0].set_yscale("log")
    ax[0].set_ylabel("time / optimal path length (us per cell of path)")
    ax[0].set_title("all queries, all algorithms (log scale)")
    ax[1].boxplot([algs[1][1], algs[0][1]], showfliers=False)
    ax[1].set_xticks([1, 2], ["RA*", "ERA*"])
    ax[1].set_title("RA* vs ERA* (no outliers)")
    fig.tight_layout()
    f = out / "box_time_per_length.png"
    fig.savefig(f, dpi=110)
    plt.close(fig)
    files.append(f.name)

    ratio = [r["ra"]["t"] / r["era"]["t"] for r in recs]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    lo, hi = 1 / 16, 16  # log bins; ratios outside are clipped into the end bins
    ax.hist(np.clip(ratio, lo, hi), bins=np.geomspace(lo, hi, 49), color="tab:blue", edgecolor="white")
    ax.set_xscale("log")
    ax.axvline(1.0, color="k", lw=1)
    ax.axvline(statistics.median(ratio), color="tab:red", ls="--", label=f"median {statistics.median(ratio):.2f}")
    ax.set_xlabel("time RA* / time ERA* (per query; > 1: ERA* faster)")
    ax.set_ylabel("queries")
    ax.legend()
    ax.set_title(f"RA*/ERA* time ratio, {len(recs)} queries")
    fig.tight_layout()
    f = out / "hist_ra_over_era.png"
    fig.savefig(f, dpi=110)
    plt.close(fig)
    files.append(f.name)

    cats = [c for c in CATEGORY_ORDER if any(r["category"] == c for r in recs)]
    fig, axes = plt.subplots(1, len(cats), figsize=(3.0 * len(cats), 3.4), squeeze=False)
    for ax, c in zip(axes[0], cats):
        sub = [r for r in recs if r["category"] == c]
        for a, col in (("astar", "tab:green"), ("ra", "tab:red"), ("era", "tab:blue")):
            ax.scatter([r[a]["len"] for r in sub], [r[a]["t"] * 1e3 for r in sub], s=6, c=col, label=KNAME[a])
        ax.set_title(c)
        ax.set_xlabel("path length")
        ax.set_yscale("log")
    axes[0][0].set_ylabel("time (ms)")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    f = out / "scatter_cost_time.png"
    fig.savefig(f, dpi=100)
    plt.close(fig)
    files.append(f.name)
    return files


# ---------------------------------------------------------------------------------------


SCRATCH = "OUT"  # how a command line shows an output folder outside the repo
SCRATCH_NOTE = " (OUT: a scratch folder outside the repo, where the run wrote)"


def repro_command(script: str, argv: list[str] | None, out: str, default_out: str = "docs/bench") -> tuple[str, str]:
    """(cmd, shown): the command line that reproduces this run from the repo's root, its
    arguments quoted for the shell, and the output folder `out` (the --out value, relative
    to the current directory) as the line shows it: relative to the repo, or SCRATCH when it
    is outside the repo (a machine-local path, of no use to anyone else: any folder does)."""
    args = list(sys.argv[1:] if argv is None else argv)
    path = Path(out) if Path(out).is_absolute() else Path.cwd() / out
    try:
        shown = path.resolve().relative_to(REPO.resolve()).as_posix()
    except ValueError:
        shown = SCRATCH
    given = False
    for i, tok in enumerate(args):
        name = tok.split("=", 1)[0]
        if len(name) >= 3 and "--out".startswith(name):  # --out, or an abbreviation argparse takes
            if "=" in tok:
                args[i] = f"--out={shown}"
            elif i + 1 < len(args):
                args[i + 1] = shown
            given = True
    if not given and shown != default_out:
        args += ["--out", shown]
    return f"PYTHONPATH=. python benchmarks/{script}" + (" " + shlex.join(args) if args else ""), shown


def machine_info():
    info = dict(python=platform.python_version(), platform=platform.platform(), cpus=os.cpu_count(),
                processor=platform.processor() or platform.machine())
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                info["cpu_model"] = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        info["loadavg_start"] = os.getloadavg()
    except OSError:
        pass
    import hashlib
    for f in ("era_route/kernels.py", "era_route/search.py"):
        try:
            info["sha256 " + f] = hashlib.sha256((REPO / f).read_bytes()).hexdigest()[:16]
        except OSError:
            pass
    import numba
    info["numpy"], info["numba"] = np.__version__, numba.__version__
    from importlib import metadata
    for mod, dist in (("tcod", "tcod"), ("pyastar2d", "pyastar2d"), ("skimage", "scikit-image"),
                      ("matplotlib", "matplotlib")):
        try:
            info[mod] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            info[mod] = None
    return info


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="smoke run: 100/500 random, 5 MovingAI maps, 10 pairs")
    ap.add_argument("--out", default="docs/bench", help="output folder (results.json/csv, table.md, PNGs)")
    ap.add_argument("--pairs", type=int, default=None, help="pairs per map (default 30, 10 with --quick)")
    ap.add_argument("--sizes", type=int, nargs="*", default=None,
                    help="random map sizes (default 100 500 1000 2000; none with --breakdown, --weighted, --versus)")
    ap.add_argument("--half-2000", action="store_true", help="only 3 of the 6 map variants at 2000x2000 (faster)")
    ap.add_argument("--peer-pairs", type=int, default=None, help="run peers on the first N pairs of each map (default all)")
    ap.add_argument("--peers", nargs="*", default=None, help="peer names to run (default all installed); '--peers' alone = none")
    ap.add_argument("--no-movingai", action="store_true")
    ap.add_argument("--repeat", type=int, default=1, help="time each kernel query N times and keep the minimum")
    ap.add_argument("--seed", type=int, default=20240601)
    ap.add_argument("--clock", choices=("cpu", "wall"), default="cpu",
                    help="per-query timer: this thread's CPU time (default; other jobs on the machine "
                         "do not count) or wall time (time.perf_counter)")
    ap.add_argument("--breakdown", action="store_true", help="only the ERA* time breakdown on the MovingAI queries")
    ap.add_argument("--versus", metavar="REV", default=None,
                    help="only this tree's ERA*/RA* kernels against those of git revision REV (interleaved, "
                         "results checked identical), on the maps selected (default sizes: none)")
    ap.add_argument("--weighted", action="store_true",
                    help="only weighted A* (unit costs) against A* on the MovingAI queries")
    args = ap.parse_args(argv)
    if args.pairs is None:
        args.pairs = 10 if args.quick else 30
    if args.breakdown or args.weighted:
        args.sizes = []
    elif args.sizes is None:
        args.sizes = [] if args.versus else [100, 500, 1000, 2000]
    global CLOCK
    CLOCK = time.thread_time if args.clock == "cpu" else time.perf_counter
    if args.peer_pairs is None:
        args.peer_pairs = args.pairs
    out = Path(args.out)
    if not out.is_absolute():
        out = Path.cwd() / out
    out.mkdir(parents=True, exist_ok=True)

    t_start = time.perf_counter()
    started = _dt.datetime.now().astimezone().isoformat(timespec="seconds")
    info = machine_info()
    peers, notes = load_peers(set(args.peers) if args.peers is not None else None)
    peer_names = [p.name for p in peers]
    era_route.warmup()
    bfs = BFSCeiling()
    rng = np.random.default_rng(args.seed)
    maps, note = build_maps(args, rng)
    if note:
        notes.append(note)
        print(note)
    print(f"{len(maps)} maps, {sum(len(m['pairs']) for m in maps)} queries; peers: {', '.join(peer_names) or 'none'}")
    for n in notes:
        print("note:", n)
    if args.breakdown or args.weighted or args.versus:
        title, h, rows = (breakdown(maps, before=args.versus) if args.breakdown else weighted_timing(maps)
                          if args.weighted else versus(maps, args.versus))
        print(title)
        print(render(h, rows))
        cmd, shown = repro_command("bench_search.py", argv, args.out)
        name = "breakdown.md" if args.breakdown else "weighted_table.md" if args.weighted else "versus_table.md"
        (out / name).write_text(
            f"<!-- generated by benchmarks/bench_search.py on {started}; do not edit by hand -->\n"
            f"Command: `{cmd}`{SCRATCH_NOTE if shown == SCRATCH else ''}; load avg at start {tuple(round(x, 2) for x in info.get('loadavg_start', ()))}\n\n"
            f"**{title}**\n\n{render(h, rows, md=True)}\n")
        print(f"wrote {out}/{name}")
        return 0

    recs = []
    for m in maps:
        t0 = time.perf_counter()
        r = run_map(m, peers, bfs, args.peer_pairs, args.repeat)
        recs += r
        e = [x["era"]["t"] for x in r]
        print(f"  {m['category']:10s} {m['name']:24s} {m['blocked'].shape[0]:5d}x{m['blocked'].shape[1]:<5d} "
              f"{len(r):3d} q  ERA* med {_med(e) * 1e3:8.3f} ms  ({time.perf_counter() - t0:6.1f} s)", flush=True)

    # sanity: every kernel found every path (pairs are connected by construction)
    lost = [(r["map"], r["pair"], a) for r in recs for a in KERNELS if not r[a]["found"]]
    if lost:
        notes.append(f"{len(lost)} kernel queries found no path: {lost[:5]}")
    summ = {c: summarize(rs, peer_names) for c, rs in groups(recs).items()}
    tables = make_tables(summ, peer_names)
    fp = find_path_timing(maps)
    if fp[2]:
        tables.append(fp)
    tgt = targets_block(summ)
    elapsed = time.perf_counter() - t_start

    text = []
    for title, h, rows in tables:
        text += ["", title, render(h, rows)]
    text += ["", "Targets", tgt]
    print("\n".join(text))

    cmd, shown = repro_command("bench_search.py", argv, args.out)
    md = [f"<!-- generated by benchmarks/bench_search.py on {started}; do not edit by hand -->",
          f"Command: `{cmd}`{SCRATCH_NOTE if shown == SCRATCH else ''}  ",
          f"Started {started}, {elapsed:.0f} s wall; machine: {info.get('cpu_model', info['processor'])}, "
          f"{info['cpus']} cores, load avg at start {tuple(round(x, 2) for x in info.get('loadavg_start', ()))}; "
          f"numpy {info['numpy']}, numba {info['numba']}, tcod {info['tcod']}, pyastar2d {info['pyastar2d']}, "
          f"scikit-image {info['skimage']}.  ",
          f"{len(maps)} maps, {len(recs)} queries, {args.pairs} pairs per map, peers on {min(args.peer_pairs, args.pairs)} pairs per map; "
          f"per-query timer: {'CPU time of the thread (time.thread_time)' if args.clock == 'cpu' else 'wall time (time.perf_counter)'}."]
    for title, h, rows in tables:
        md += ["", f"**{title}**", "", render(h, rows, md=True)]
    md += ["", "**Targets**", "", "```", tgt, "```"]
    if notes:
        md += ["", "Notes:"] + [f"- {n}" for n in notes]
    md += ["", "Peer models:"] + [f"- **{p.name}**: {p.model}" for p in peers]
    (out / "table.md").write_text("\n".join(md) + "\n")

    plots = make_plots(recs, peer_names, out)
    result = dict(started=started, elapsed_s=elapsed, command=cmd, args=vars(args) | {"out": shown}, machine=info,
                  notes=notes,
                  paper=PAPER, paper_extra=PAPER_EXTRA,
                  peers={p.name: p.model for p in peers},
                  maps=[{k: v for k, v in m.items() if k not in ("blocked", "pairs")} | dict(shape=list(m["blocked"].shape))
                        for m in maps],
                  summary=summ, plots=plots, queries=recs)
    def clean(x):  # strict JSON: NaN / inf -> null
        if isinstance(x, float) and not math.isfinite(x):
            return None
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        if isinstance(x, np.generic):
            return clean(x.item())
        return x

    with open(out / "results.json", "w") as f:
        json.dump(clean(result), f, indent=1, allow_nan=False)
    cols = ["category", "map", "pair", "start", "goal", "ref"]
    fields = cols + [f"{a}_{k}" for a in KERNELS + CC_KERNELS for k in ("t", "len", "exp")] + ["bfs_t", "bfs_visited"] + \
        [f"{pn}_{k}" for pn in peer_names for k in ("t", "len", "cuts", "ok")]
    with open(out / "results.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(fields)
        for r in recs:
            row = [r["category"], r["map"], r["pair"], f"{r['start'][0]} {r['start'][1]}", f"{r['goal'][0]} {r['goal'][1]}",
                   "" if r["ref"] is None else r["ref"]]
            row += [r[a][k] for a in KERNELS + CC_KERNELS for k in ("t", "len", "exp")]
            row += [r["bfs"]["t"], r["bfs"]["visited"]]
            for pn in peer_names:
                p = r.get(pn)
                row += [p[k] for k in ("t", "len", "cuts", "ok")] if p else ["", "", "", ""]
            w.writerow(row)
    print(f"\nwrote {out}/results.json, results.csv, table.md, {', '.join(plots)} ({elapsed:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
