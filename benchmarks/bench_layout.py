"""Layout-obstacle benchmark: `obstacles_from` load and rasterise time on hierarchical GDS.

    python benchmarks/bench_layout.py [--quick] [--repeat 3] [--out docs/bench/layout_table.md]

Each case writes (in a temporary folder, with KLayout) a GDS whose top cell holds an
N x N array (pitch 4 um) of one cell with an L-shaped polygon and a polygon with a 45-degree
edge on 1/0, and a 1 um square on 2/0 (mapped to every layer); the die is (4N + 4) um square,
pitch 1 um, two layers. Reported, as medians over `--repeat` runs:

* load: `load_design` (read the GDS, flatten, merge, convert to Shapely, validate);
* rasterise: `rasterise(design)`, whose per-shape cache computes the copies of the cell
  (same shape at the same offset to the grid) once;
* baseline: `rasterise(design, cache=False)`, every shape computed on the grid (the same
  result, checked), and the ratio baseline / rasterise.

``--quick``: N = 10 and 30 only.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import klayout.db as db
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import era_route as er  # noqa: E402
from era_route.raster import rasterise  # noqa: E402


def write_gds(path: Path, n: int) -> None:
    ly = db.Layout()
    ly.dbu = 0.001
    l1, l2 = ly.layer(1, 0), ly.layer(2, 0)
    top, cell = ly.create_cell("TOP"), ly.create_cell("CELL")
    um = 1000
    cell.shapes(l1).insert(db.Polygon([db.Point(x * um // 10, y * um // 10) for x, y in
                                       [(0, 0), (12, 0), (12, 4), (4, 4), (4, 12), (0, 12)]]))
    cell.shapes(l1).insert(db.Polygon([db.Point(x * um // 10, y * um // 10) for x, y in
                                       [(18, 14), (30, 14), (30, 20), (24, 26), (18, 26)]]))
    cell.shapes(l2).insert(db.Box(2 * um, 0, 3 * um, um))
    top.insert(db.CellInstArray(cell.cell_index(), db.Trans(db.Vector(2 * um, 2 * um)),
                                db.Vector(4 * um, 0), db.Vector(0, 4 * um), n, n))
    opt = db.SaveLayoutOptions()
    opt.gds2_write_timestamps = False
    ly.write(str(path), opt)


def design(gds: Path, n: int) -> dict:
    size = 4 * n + 4
    return {
        "name": f"layout{n}", "die": [0, 0, size, size], "grid": {"pitch": 1.0},
        "rules": {"wire_width": 0.4, "spacing": 0.4},
        "layers": [{"name": "M1", "gds": [10, 0]}, {"name": "M2", "gds": [20, 0]}],
        "obstacles_from": {"file": str(gds), "layers": {"1/0": "M1", "2/0": "*"}},
        "nets": [{"name": "a", "pins": [{"at": [0.5, 0.5]}, {"at": [size - 0.5, size - 0.5]}]}],
    }


def timed(fn, repeat: int):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main() -> None:
    ap = argparse.ArgumentParser(description="obstacles_from load / rasterise benchmark")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    sizes = (10, 30) if args.quick else (10, 30, 60)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            gds = Path(tmp) / f"a{n}.gds"
            write_gds(gds, n)
            raw = design(gds, n)
            t_load, des = timed(lambda: er.load_design(raw), args.repeat)
            t_new, a = timed(lambda: rasterise(des), args.repeat)
            t_old, b = timed(lambda: rasterise(des, cache=False), args.repeat)
            assert np.array_equal(a.blocked, b.blocked) and np.array_equal(a.forbidden, b.forbidden)
            rows.append((n * n, len(des.obstacles), int(np.prod(a.blocked.shape)), t_load, t_new, t_old))
    head = "| instances | obstacles | grid nodes | load s | rasterise s | baseline (no cache) s | ratio |"
    lines = [head, "|---:|---:|---:|---:|---:|---:|---:|"]
    for inst, obs, nodes, t_load, t_new, t_old in rows:
        lines.append(f"| {inst} | {obs} | {nodes} | {t_load:.3f} | {t_new:.3f} | {t_old:.3f} | "
                     f"{t_old / t_new:.1f} |")
    text = "\n".join(lines) + f"\n\nmedians of {args.repeat} runs; `python benchmarks/bench_layout.py`\n"
    print(text)
    if args.out is not None:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
