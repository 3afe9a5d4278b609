"""A wire beside its own pin (issue 11): on a layer whose spacing table asks more from a
width on, a wire running on beside a narrower pin of its net would merge with it into copper
that wide, which the checkers (both engines, by each net's merged copper) then hold to the
table's spacing from every other net's copper. The router does not take such runs
(`pins.merge_forbids`)."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, box

import era_route as er
from era_route.check import _wide_part
from era_route.drc import klayout_check
from era_route.grid import DIRS, GridGeometry
from era_route.model import Design, GridSpec, Layer, Net, Pin, Rules, SpacingTable, ViaDef
from era_route.pins import MERGE_TOL, merge_forbids
from era_route.router import Router

#: ispd18_test1's Metal1: 0.06 um wires, 0.06 um spacing, 0.1 um from a width of 0.1 um
TABLE = SpacingTable(lengths=(0.0,), widths=(0.0, 0.1), spacings=((0.06,), (0.1,)))
W, P = 0.06, 0.095


def design() -> Design:
    """A's pin (0.08 um wide) sits 0.1 um from B's; the grid's columns cut A's pin off its
    centre (at x 2.28 and 2.375: a wire there along the pin is 0.13 / 0.105 um of copper)."""
    layers = (Layer("M1", (1, 0), width=W, spacing=0.06, spacing_table=TABLE),
              Layer("M2", (2, 0), width=0.07, spacing=0.07))
    via = ViaDef("V1", (3, 0), 0.07, "M1", "M2", bottom=(-0.035, -0.035, 0.035, 0.035),
                 cut=(-0.035, -0.035, 0.035, 0.035), top=(-0.035, -0.035, 0.035, 0.035))
    nets = (Net("A", (Pin(layer="M1", rect=(2.30, 2.0, 2.38, 2.5), path="A.p0"),
                      Pin(layer="M1", rect=(2.30, 3.6, 2.38, 3.7), path="A.p1")), path="A"),
            Net("B", (Pin(layer="M1", rect=(2.12, 2.0, 2.20, 2.5), path="B.p0"),
                      Pin(layer="M1", rect=(0.5, 2.2, 0.58, 2.3), path="B.p1")), path="B"))
    return Design("merged", "um", (0.0, 0.0, 5.0, 5.0), GridSpec(P, (0.0, 0.0)), Rules(W, 0.06, 1.0),
                  layers, (via,), (), nets)


def _run_copper(grid, r, c, k, cap="round"):
    """A wire from the node before (r, c) along move k to the node after."""
    dr, dc = int(DIRS[k, 0]), int(DIRS[k, 1])
    xs, ys = grid.xy(np.array([r - dr, r + dr]), np.array([c - dc, c + dc]))
    return LineString([(xs[0], ys[0]), (xs[1], ys[1])]).buffer(W / 2.0, cap_style=cap, join_style="mitre")


def _wide(geom, w) -> bool:
    return not _wide_part(np.array([geom], dtype=object), w)[0].is_empty


def test_forbidden_runs_are_those_that_make_wide_copper():
    """Every run the checker would find wide (round ends, as the GDS draws them) is
    forbidden, both moves from both ends; every forbidden move belongs to a run that is wide
    within MERGE_TOL with square ends (which hold the round ones)."""
    d = design()
    router = Router(d)
    grid = GridGeometry.of(d)
    site = router.sites[0][0]  # A's pin beside B's
    got = merge_forbids(d, grid, site)
    forbidden = {tuple(int(v) for v in row) for row in got}
    pin = box(2.30, 2.0, 2.38, 2.5)
    runs = set()  # (r, c, k) of the runs merge_forbids must forbid or may
    for r in range(16, 32):
        for c in range(20, 29):
            for k in range(4):
                cop = _run_copper(grid, r, c, k)
                if not _run_copper(grid, r, c, k, "square").intersects(pin):
                    continue
                union = cop.union(pin)
                if _wide(union, 0.1):  # wide to the checker (its tolerance): must be forbidden
                    dr, dc = int(DIRS[k, 0]), int(DIRS[k, 1])
                    assert {(0, r, c, k), (0, r, c, k + 4), (0, r + dr, c + dc, k + 4),
                            (0, r - dr, c - dc, k)} <= forbidden, (r, c, k)
                if _wide(_run_copper(grid, r, c, k, "square").union(pin), 0.1 - 2 * (MERGE_TOL - 0.001)):
                    runs.add((r, c, k))
    assert len(runs) >= 8
    for lay, r, c, move in forbidden:  # each forbidden move is a move of a wide run
        k, back = move % 4, move >= 4
        dr, dc = int(DIRS[k, 0]), int(DIRS[k, 1])
        centres = {(r, c, k), (r - dr, c - dc, k)} if back else {(r, c, k), (r + dr, c + dc, k)}
        assert lay == 0 and centres & runs, (r, c, move)


def test_routes_clean_by_merged_width_on_both_engines(tmp_path):
    d = design()
    result = er.route(d)
    assert not result.failed, [n.reason for n in result.failed]
    files = er.write_all(result, tmp_path, ["gds", "def"])
    for report in (er.check_gds(d, files["gds"]), er.check_def(d, files["def"], [files["lef"]]),
                   klayout_check(d, files["gds"]), klayout_check(d, files["def"], [files["lef"]])):
        assert report.ok, report.summary()
