"""Generate designs/dense.json: a few hundred nets on two layers, 400 x 400 routing nodes.

Deterministic: a seeded `random.Random` and a stable JSON layout (sorted keys, fixed line
breaking), so rerunning this script rewrites a byte-identical file:

    python designs/make_dense.py            # writes designs/dense.json next to this script
    python designs/make_dense.py -o out.json

Construction. The die is cut into 8 x 8 um cells; a pin may only sit at the centre of a cell
(a node, since the grid origin is the die corner + pitch/2), so pins of different nets are at
least 6 um apart and never collide. Obstacles are whole blocks of cells shrunk by 1 um, with a
free ring of cells around each one; no pin sits in an obstacle's cells on any layer, so every
pin is >= 3.5 um clear of every obstacle. Nets are mostly short (pins within 4 cells of the
first pin) with some medium ones (within 12 cells); 2-4 pins each, on M1 or M2, mostly node
points, some small rect pads and a few off-grid points (joined by a stub).
"""

from __future__ import annotations

import argparse
import json
import random
from pathlib import Path
from typing import Any

SEED = 20250117
CELL = 8  # um; the pin lattice
CELLS = 50  # per axis: 50 * 8 = 400 um = 400 nodes at pitch 1
N_NETS = 350
N_OBSTACLES = 14


def dumps(value: Any, indent: int = 0, sort_keys: bool = True, width: int = 110) -> str:
    """JSON text with small values on one line and big ones broken up, one item a line."""
    flat = json.dumps(value, sort_keys=sort_keys, separators=(", ", ": "))
    if not isinstance(value, (dict, list)) or len(flat) + indent <= width:
        return flat
    pad = " " * (indent + 2)
    if isinstance(value, dict):
        keys = sorted(value) if sort_keys else list(value)
        items = [
            f"{pad}{json.dumps(k)}: {dumps(value[k], indent + 2, sort_keys, width)}" for k in keys
        ]
        return "{\n" + ",\n".join(items) + "\n" + " " * indent + "}"
    items = [pad + dumps(v, indent + 2, sort_keys, width) for v in value]
    return "[\n" + ",\n".join(items) + "\n" + " " * indent + "]"


def _num(v: float) -> float | int:
    v = round(v, 3)
    return int(v) if v == int(v) else v


def make_dense(seed: int = SEED) -> dict[str, Any]:
    rng = random.Random(seed)

    # Obstacles: blocks of cells, each with a free ring of cells around it.
    blocked: set[tuple[int, int]] = set()  # cells inside an obstacle (no pins there)
    reserved: set[tuple[int, int]] = set()  # obstacle cells plus their ring (no new obstacle)
    obstacles: list[dict[str, Any]] = []
    tries = 0
    while len(obstacles) < N_OBSTACLES and tries < 10_000:
        tries += 1
        w, h = rng.randint(1, 5), rng.randint(1, 5)
        ci, cj = rng.randint(1, CELLS - 1 - w), rng.randint(1, CELLS - 1 - h)
        cells = {(i, j) for i in range(ci, ci + w) for j in range(cj, cj + h)}
        ring = {(i, j) for i in range(ci - 1, ci + w + 1) for j in range(cj - 1, cj + h + 1)}
        if ring & reserved:
            continue
        blocked |= cells
        reserved |= ring
        ob: dict[str, Any] = {
            "rect": [ci * CELL + 1, cj * CELL + 1, (ci + w) * CELL - 1, (cj + h) * CELL - 1]
        }
        layer = rng.choice([None, None, "M1", "M2"])  # half block both layers
        if layer is not None:
            ob["layer"] = layer
        obstacles.append(ob)

    free = [(i, j) for i in range(CELLS) for j in range(CELLS) if (i, j) not in blocked]
    used: set[tuple[int, int]] = set()

    def pick_near(ci: int, cj: int, radius: int) -> tuple[int, int] | None:
        for _ in range(60):
            i = ci + rng.randint(-radius, radius)
            j = cj + rng.randint(-radius, radius)
            if 0 <= i < CELLS and 0 <= j < CELLS and (i, j) not in blocked and (i, j) not in used:
                return (i, j)
        return None

    def pin(i: int, j: int) -> dict[str, Any]:
        cx, cy = i * CELL + CELL / 2 + 0.5, j * CELL + CELL / 2 + 0.5  # a node centre
        layer = "M1" if rng.random() < 0.6 else "M2"
        kind = rng.random()
        if kind < 0.15:
            p: dict[str, Any] = {"rect": [_num(cx - 1.2), _num(cy - 1.2), _num(cx + 1.2), _num(cy + 1.2)]}
        elif kind < 0.20:
            p = {"at": [_num(cx + rng.choice([-0.3, 0.2, 0.35])), _num(cy + rng.choice([-0.25, 0.3]))]}
        else:
            p = {"at": [_num(cx), _num(cy)]}
        p["layer"] = layer
        return p

    nets: list[dict[str, Any]] = []
    while len(nets) < N_NETS:
        k = rng.choices([2, 3, 4], weights=[50, 35, 15])[0]
        radius = rng.randint(1, 4) if rng.random() < 0.7 else rng.randint(5, 12)
        first = rng.choice(free)
        if first in used:
            continue
        sites = [first]
        used.add(first)
        for _ in range(k - 1):
            site = pick_near(*first, radius)
            if site is None:
                break
            sites.append(site)
            used.add(site)
        if len(sites) < 2:
            used.discard(first)
            continue
        nets.append({"name": f"n{len(nets):03d}", "pins": [pin(i, j) for i, j in sites]})

    return {
        "name": "dense",
        "description": (
            f"Generated by designs/make_dense.py (seed {seed}): {N_NETS} nets of 2-4 pins on "
            "two layers, 400 x 400 nodes, pins on an 8 um lattice, some obstacles."
        ),
        "units": "um",
        "die": [0, 0, CELLS * CELL, CELLS * CELL],
        "grid": {"pitch": 1.0},
        "rules": {"wire_width": 0.4, "spacing": 0.4, "via_cost": 3.0},
        "layers": [{"name": "M1", "gds": [10, 0]}, {"name": "M2", "gds": [20, 0]}],
        "vias": [{"name": "V1", "gds": [15, 0], "size": 0.4}],
        "obstacles": obstacles,
        "nets": nets,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", type=Path, default=Path(__file__).with_name("dense.json"))
    ap.add_argument("--seed", type=int, default=SEED)
    args = ap.parse_args()
    args.output.write_text(dumps(make_dense(args.seed)) + "\n", encoding="utf-8")
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
