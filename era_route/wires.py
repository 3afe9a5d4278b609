"""A routed net's geometry in micrometres, from its grid paths: the wires (straight runs
per layer, collinear points merged), pin stubs, vias and bend counts of its `NetResult`."""

from __future__ import annotations

import numpy as np

from .grid import GridGeometry
from .model import Design
from .pins import PinSite
from .result import NetResult, Via, Wire


def fill_geometry(res: NetResult, design: Design, grid: GridGeometry, sites: list[PinSite],
                  paths: list[np.ndarray]) -> None:
    """A routed net's wires (merged straight runs per layer, and pin stubs), vias and bends,
    in um, into `res`, from its grid paths."""
    g = grid
    layers = design.layers
    for site in sites:
        if site.stub is not None:
            res.wires.append(Wire(layers[site.layer].name, site.stub, stub=True))
        if site.via is not None:  # a pin-access via, off the grid, on the pin
            lay, x, y, alt = site.via
            res.vias.append(Via(lay, x, y, alt))
            if site.patch is not None:  # its bottom layer's copper made up to the minimum area
                res.wires.append(Wire(layers[lay].name, site.patch, stub=True))
    for path in paths:
        if len(path) < 2:
            continue
        start = 0
        for k in range(1, len(path) + 1):
            if k == len(path) or path[k, 0] != path[start, 0]:
                run = path[start:k]
                if len(run) >= 2:
                    pts = _merge_collinear(run[:, 1:])
                    xs, ys = g.xy(pts[:, 0], pts[:, 1])
                    res.wires.append(Wire(layers[int(run[0, 0])].name,
                                          tuple((float(x), float(y)) for x, y in zip(xs, ys))))
                    b45, b90 = _bends(run[:, 1:])
                    res.bends45 += b45
                    res.bends90 += b90
                if k < len(path):
                    lo = min(int(path[k - 1, 0]), int(path[k, 0]))
                    x, y = g.xy(path[k, 1], path[k, 2])
                    res.vias.append(Via(lo, float(x), float(y)))
                start = k
    res.length = sum(wire.length for wire in res.wires)


def _merge_collinear(rc: np.ndarray) -> np.ndarray:
    """Drop interior points where the direction does not change."""
    if len(rc) <= 2:
        return rc
    d = np.diff(rc, axis=0)
    turn = np.any(d[1:] != d[:-1], axis=1)
    keep = np.concatenate([[True], turn, [True]])
    return rc[keep]


def _bends(rc: np.ndarray) -> tuple[int, int]:
    """(45-degree, 90-degree-or-sharper) direction changes along a planar run."""
    if len(rc) < 3:
        return 0, 0
    d = np.diff(rc, axis=0)
    ang = np.arctan2(d[:, 0], d[:, 1])
    turn = np.abs((np.diff(ang) + np.pi) % (2 * np.pi) - np.pi)
    b45 = int(np.count_nonzero(np.isclose(turn, np.pi / 4)))
    b90 = int(np.count_nonzero(turn > np.pi / 4 + 1e-9))
    return b45, b90
