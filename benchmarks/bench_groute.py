"""The global route on ispd18_test1: time, overflow, and our guides against the shared guide.

    PYTHONPATH=. python benchmarks/bench_groute.py [--wiring octilinear|manhattan]
                                                   [--out DIR] [--design-dir DIR]

The design is imported as `era-route ispd18_test1.input.def --lef ispd18_test1.input.lef`
imports it (era_route.load_def, default grid) and rasterised once (era_route.raster);
pins are `groute.pin_nodes` (the nodes under each pin's shapes), not the router's pin
sites. Then, per configuration (GCell grid x direction rule), the capacities and the
global route (`groute.global_route`, default settings) are timed, and our guides are
compared with `ispd18_test1.input.guide` (the ISPD 2018 format, read by
`guides.read_guides`) by area: per net and layer, the fraction of our guide area that lies
inside theirs and of theirs inside ours, summed over nets; "2-D" does the same with the
layers merged. `--out DIR` writes our guides there (`<config>.guide`). Configurations:

* `tracks15`: uniform GCells of 15 wire pitches (`groute.default_gcells`);
* `guide-grid`: the GCell grid of the shared guide (`groute.guide_gcells`), 3.0 x 2.85 um;
* `fine`: uniform GCells of 10 nodes (about 200 x 200 GCells), for the scaling.

each with `directions=design` (octilinear: every layer both ways) and `preferred` (each
layer its LEF direction only, as the contest's guides are).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

import era_route as er  # noqa: E402
from era_route import groute as G  # noqa: E402
from era_route.grid import GridGeometry  # noqa: E402
from era_route.guides import def_units, read_guides, route_guides, write_guides  # noqa: E402
from era_route.raster import rasterise  # noqa: E402
from era_route.tech import Tech  # noqa: E402


def coverage(ours: dict, theirs: dict, layers: int) -> tuple[float, float, float, float, float]:
    """(ours in theirs, theirs in ours, same with layers merged (2 values), our area /
    theirs), by area over every net both have; exact on the nets' rectangle edges."""
    inter = area_o = area_t = 0
    inter2 = area_o2 = area_t2 = 0
    for name in sorted(set(ours) & set(theirs)):
        o, t = ours[name], theirs[name]
        if not o or not t:
            area_o += sum((r[3] - r[1]) * (r[4] - r[2]) for r in o)
            area_t += sum((r[3] - r[1]) * (r[4] - r[2]) for r in t)
            continue
        xs = np.unique([v for r in o + t for v in (r[1], r[3])])
        ys = np.unique([v for r in o + t for v in (r[2], r[4])])
        w = np.outer(np.diff(ys), np.diff(xs)).astype(np.float64)  # cell areas (rows = y)
        masks = []
        for rects in (o, t):
            m = np.zeros((layers, len(ys) - 1, len(xs) - 1), bool)
            for lay, x1, y1, x2, y2 in rects:
                m[lay, np.searchsorted(ys, y1):np.searchsorted(ys, y2), np.searchsorted(xs, x1):np.searchsorted(xs, x2)] = True
            masks.append(m)
        mo, mt = masks
        area_o += float((mo * w).sum())
        area_t += float((mt * w).sum())
        inter += float(((mo & mt) * w).sum())
        po, pt = mo.any(axis=0), mt.any(axis=0)
        area_o2 += float((po * w).sum())
        area_t2 += float((pt * w).sum())
        inter2 += float(((po & pt) * w).sum())
    return (inter / max(area_o, 1), inter / max(area_t, 1), inter2 / max(area_o2, 1), inter2 / max(area_t2, 1),
            area_o / max(area_t, 1))


def layer_share(route: G.GlobalRoute) -> str:
    """Planar GCell edges per layer, in % of all."""
    L = route.gcells.shape[0]
    h, v, _ = route.capacity.views(route.usage)
    per = h.sum(axis=(1, 2)) + v.sum(axis=(1, 2))
    tot = max(int(per.sum()), 1)
    return " ".join(f"{100 * int(per[i]) / tot:.0f}" for i in range(L))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--design-dir", type=Path, default=REPO.parent / "shared" / "designs-real" / "ispd18_test1")
    ap.add_argument("--wiring", default="octilinear", choices=("octilinear", "manhattan"))
    ap.add_argument("--out", type=Path, default=None, help="write our guides into this folder")
    args = ap.parse_args()
    d = args.design_dir
    dfile, lef, gfile = d / "ispd18_test1.input.def", d / "ispd18_test1.input.lef", d / "ispd18_test1.input.guide"
    if not dfile.is_file():
        sys.exit(f"bench_groute: {dfile} not found (../shared/designs-real is absent)")
    t0 = time.perf_counter()
    design = er.load_def(dfile, [lef], wiring=args.wiring)
    t_load = time.perf_counter() - t0
    grid = GridGeometry.of(design)
    t0 = time.perf_counter()
    raster = rasterise(design, grid)
    t_raster = time.perf_counter() - t0
    t0 = time.perf_counter()
    pins = G.pin_nodes(design, grid)
    t_pins = time.perf_counter() - t0
    theirs = read_guides(gfile, design) if gfile.is_file() else None
    G.warmup()
    print(f"ispd18_test1 ({args.wiring}): {len(design.nets)} nets, grid {grid.layers} x {grid.rows} x "
          f"{grid.cols} nodes at {grid.pitch:g} um; load {t_load:.1f} s, rasterise {t_raster:.1f} s, "
          f"pin nodes {t_pins:.1f} s")
    if theirs is not None:
        print(f"shared guide: {len(theirs)} nets, {sum(len(r) for r in theirs.values())} rectangles")
    configs = [("tracks15", G.default_gcells(design, grid))]
    if theirs is not None:
        configs.append(("guide-grid", G.guide_gcells(design, grid, theirs, def_units(design))))
    configs.append(("fine", G.uniform_gcells(design, grid, 10)))
    tech = Tech.of(design)
    head = ("| config | directions | GCells (L x R x C) | capacity s | route s | overflow (edges, max) | "
            "WL GCells | vias | rounds | reroutes | expanded | planar use per layer % | ours in theirs | "
            "theirs in ours | 2-D ours in theirs | 2-D theirs in ours | area ours / theirs |")
    print()
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for name, gc in configs:
        for directions in ("design", "preferred"):
            t0 = time.perf_counter()
            cap = G.capacities(gc, raster.blocked, raster.forbidden, tech, directions=directions)
            t_cap = time.perf_counter() - t0
            route = G.global_route(cap, pins, names=[n.name for n in design.nets])
            s = route.stats
            ours = route_guides(route, design)
            if args.out is not None:
                args.out.mkdir(parents=True, exist_ok=True)
                write_guides(args.out / f"{name}-{directions}.guide", design, ours)
            cov = coverage(ours, theirs, grid.layers) if theirs is not None else (float("nan"),) * 5
            L, R, C = gc.shape
            print(f"| {name} | {directions} | {L} x {R} x {C} | {t_cap:.2f} | {s.time_s:.2f} | "
                  f"{s.overflow} ({s.overflowed_edges}, {s.max_overflow}) | {s.wirelength} | {s.vias} | "
                  f"{s.iterations} | {s.rerouted} | {s.expanded} | {layer_share(route)} | "
                  f"{100 * cov[0]:.1f} % | {100 * cov[1]:.1f} % | {100 * cov[2]:.1f} % | {100 * cov[3]:.1f} % | "
                  f"{cov[4]:.2f} |", flush=True)
    if theirs is not None:
        gc = configs[1][1]
        L, R, C = gc.shape
        print(f"\nthe shared guide itself: {sum(len(r) for r in theirs.values())} rectangles on the "
              f"{R} x {C} grid; failed nets in our routes: none unless listed above")


if __name__ == "__main__":
    main()
