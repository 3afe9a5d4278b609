"""Readers for Sturtevant's MovingAI grid benchmarks (`.map` / `.map.scen`), numpy only.

Conventions (see ../shared/benchmarks/movingai/README.md):

- A map is returned as a bool array ``blocked[row, col]`` (True = blocked), shape (H, W).
  Exactly ``.``, ``G`` and ``S`` are free; every other character is blocked.
- MovingAI coordinates are ``x = column``, ``y = row``; `Scenario.start` / `.goal` give
  ``(row, col)`` tuples, ready for `era_route.Searcher.find`.
- Street maps use CRLF line endings; ``\\r`` is stripped.
- `optimal` is the no-corner-cutting octile length (diagonal 1.414213562 in hog2, so compare
  with a tolerance: 1e-6 in practice, 5e-4 for ``w_woundedcoast``, whose file has 6 digits).

Also here, because tests and benchmarks both need it without scipy: `label_components`,
connected components of the free cells. With 8 moves and no corner cutting, two free cells
are connected exactly when they are 4-connected (a diagonal move needs both orthogonal
cells free, so it can always be replaced by two orthogonal moves), so 4-connectivity is
the right one for no-corner-cutting searches.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np

FREE_CHARS = b".GS"


@dataclass(frozen=True)
class Scenario:
    bucket: int
    map_name: str
    width: int
    height: int
    start_x: int
    start_y: int
    goal_x: int
    goal_y: int
    optimal: float

    @property
    def start(self) -> tuple[int, int]:
        """(row, col) of the start."""
        return (self.start_y, self.start_x)

    @property
    def goal(self) -> tuple[int, int]:
        """(row, col) of the goal."""
        return (self.goal_y, self.goal_x)


def read_map(path: str | os.PathLike) -> np.ndarray:
    """Blocked mask (H, W), True = blocked, of a MovingAI `.map` file."""
    data = Path(path).read_bytes().replace(b"\r", b"")
    lines = data.split(b"\n")
    header: dict[str, str] = {}
    i = 0
    while i < len(lines):
        line = lines[i].strip()
        i += 1
        if line == b"map":
            break
        if line:
            key, _, value = line.decode("ascii").partition(" ")
            header[key.lower()] = value.strip()
    else:
        raise ValueError(f"{path}: no 'map' line")
    try:
        h, w = int(header["height"]), int(header["width"])
    except (KeyError, ValueError) as e:
        raise ValueError(f"{path}: bad header {header}") from e
    rows = lines[i:i + h]
    if len(rows) < h or any(len(r) < w for r in rows):
        raise ValueError(f"{path}: expected {h} rows of {w} characters")
    grid = np.frombuffer(b"".join(r[:w] for r in rows), dtype=np.uint8).reshape(h, w)
    free = np.zeros((h, w), dtype=bool)
    for ch in FREE_CHARS:
        free |= grid == ch
    return ~free


def read_scen(path: str | os.PathLike) -> list[Scenario]:
    """Scenarios of a `.map.scen` file (version 1: 9 tab-separated fields per line)."""
    out: list[Scenario] = []
    text = Path(path).read_text().replace("\r", "")
    for n, line in enumerate(text.split("\n")):
        if not line.strip() or line.lower().startswith("version"):
            continue
        f = line.split("\t")
        if len(f) < 9:
            f = line.split()
        if len(f) < 9:
            raise ValueError(f"{path}:{n + 1}: expected 9 fields, got {len(f)}")
        out.append(Scenario(int(f[0]), os.path.basename(f[1]), int(f[2]), int(f[3]),
                            int(f[4]), int(f[5]), int(f[6]), int(f[7]), float(f[8])))
    return out


def scen_tolerance(scenarios: Iterable[Scenario] | str) -> float:
    """Absolute tolerance for comparing an exact-sqrt(2) length with the file's `optimal`:
    1e-5 for 8-decimal files (covers the longest maze problems), 5e-4 for w_woundedcoast."""
    name = scenarios if isinstance(scenarios, str) else next(iter(scenarios)).map_name
    return 5e-4 if "woundedcoast" in name else 1e-5


def pick_scenarios(scenarios: list[Scenario], n: int, rng: np.random.Generator | None = None,
                   skip_zero: bool = True) -> list[Scenario]:
    """`n` scenarios spread evenly over the buckets (one per chosen bucket, chosen at random
    inside the bucket with `rng`, or the first one when rng is None)."""
    by_bucket: dict[int, list[Scenario]] = {}
    for s in scenarios:
        if skip_zero and s.optimal == 0:
            continue
        by_bucket.setdefault(s.bucket, []).append(s)
    buckets = sorted(by_bucket)
    if not buckets:
        return []
    if n >= len(buckets):
        chosen = buckets
    else:
        idx = np.unique(np.round(np.linspace(0, len(buckets) - 1, n)).astype(int))
        chosen = [buckets[i] for i in idx]
    out = []
    for b in chosen:
        group = by_bucket[b]
        out.append(group[int(rng.integers(len(group)))] if rng is not None else group[0])
    return out


def find_maps(root: str | os.PathLike) -> dict[str, tuple[Path, Path | None]]:
    """name -> (map path, scen path or None) for every `<root>/maps/*.map`."""
    root = Path(root)
    out: dict[str, tuple[Path, Path | None]] = {}
    for m in sorted((root / "maps").glob("*.map")):
        scen = root / "scen" / (m.name + ".scen")
        out[m.stem] = (m, scen if scen.exists() else None)
    return out


def category(name: str) -> str:
    """Benchmark family of a map name: maze, room, street, random or game."""
    n = name.lower()
    if n.startswith("maze"):
        return "mazes"
    if "room" in n:
        return "rooms"
    if n.startswith(("berlin", "boston", "paris")):
        return "streets"
    if n.startswith("random"):
        return "random512"
    return "games"


def label_components(blocked: np.ndarray) -> tuple[np.ndarray, int]:
    """4-connected components of the free cells: (labels int32 (H, W), count). Label 0 is
    blocked; components are numbered 1..count in row-major order of their first cell.

    Works on horizontal runs of free cells: runs in adjacent rows that share a column are
    joined with a small union-find, so the Python loop is over runs, not cells."""
    free = ~np.asarray(blocked, dtype=bool)
    h, w = free.shape
    if free.size == 0:
        return np.zeros((h, w), dtype=np.int32), 0
    left = np.zeros_like(free)
    left[:, 1:] = free[:, :-1]
    starts = free & ~left
    run = np.cumsum(starts.reshape(-1)).reshape(h, w).astype(np.int64)  # run id 1..R on free cells
    run[~free] = 0
    nruns = int(run.max())
    parent = np.arange(nruns + 1, dtype=np.int64)
    both = free[:-1] & free[1:]
    a, b = run[:-1][both], run[1:][both]
    if a.size:
        pairs = np.unique(a * (nruns + 1) + b)
        a, b = pairs // (nruns + 1), pairs % (nruns + 1)
        p = parent.tolist()
        for x, y in zip(a.tolist(), b.tolist()):
            while p[x] != x:
                p[x] = p[p[x]]
                x = p[x]
            while p[y] != y:
                p[y] = p[p[y]]
                y = p[y]
            if x != y:
                if x < y:
                    p[y] = x
                else:
                    p[x] = y
        parent = np.array(p, dtype=np.int64)
        # flatten the forest by pointer jumping
        for _ in range(64):
            nxt = parent[parent]
            if np.array_equal(nxt, parent):
                break
            parent = nxt
    roots = parent
    uniq, comp = np.unique(roots[1:], return_inverse=True)
    lut = np.zeros(nruns + 1, dtype=np.int32)
    lut[1:] = comp.astype(np.int32) + 1
    return lut[run], int(len(uniq))


def largest_component(blocked: np.ndarray) -> np.ndarray:
    """Bool mask of the largest 4-connected free component (empty mask if no free cell)."""
    labels, n = label_components(blocked)
    if n == 0:
        return np.zeros(labels.shape, dtype=bool)
    sizes = np.bincount(labels.reshape(-1), minlength=n + 1)
    sizes[0] = 0
    return labels == int(np.argmax(sizes))
