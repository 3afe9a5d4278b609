"""Minimum area (LEF AREA, `layers[i].min_area`): a via stack through a layer with a
minimum area leaves only two via pads there; the router grows such a piece by a stub on
the grid, and the independent checker, on GDS and DEF, finds no violation."""

from __future__ import annotations

import pytest

import era_route as er
from era_route import minarea
from test_route import assert_consistent, grid_problems


def _stack(min_area, obstacles=()):
    layers = [{"name": "M1", "gds": [10, 0]}, {"name": "M2", "gds": [20, 0], "direction": "horizontal"},
              {"name": "M3", "gds": [30, 0]}]
    if min_area is not None:
        layers[1]["min_area"] = min_area
    return er.load_design({
        "name": "stack", "die": [0, 0, 20, 20], "grid": {"pitch": 0.5},
        "rules": {"wire_width": 0.2, "spacing": 0.2, "via_cost": 1.0}, "layers": layers,
        "vias": [{"name": "V1", "gds": [15, 0], "size": 0.2}, {"name": "V2", "gds": [25, 0], "size": 0.2}],
        "obstacles": list(obstacles),
        "nets": [{"name": "n", "pins": [{"at": [5.25, 5.25], "layer": "M1"}, {"at": [5.25, 5.25], "layer": "M3"}]}],
    })


def _checks(d, result, tmp_path):
    files = er.write_all(result, tmp_path, ["gds", "def"])
    failed = [n.name for n in result.failed]
    return (er.check_gds(d, files["gds"], failed_nets=failed),
            er.check_def(d, files["def"], [files["lef"]], failed_nets=failed))


def test_a_via_stack_is_grown_to_the_minimum_area(tmp_path):
    plain = er.route(_stack(None)).nets[0]
    assert plain.status == "routed" and plain.wires == [] and len(plain.vias) == 2  # a bare stack
    d = _stack(1.0)
    result = er.route(d)
    n = result.nets[0]
    assert n.status == "routed" and len(n.vias) == 2
    (stub,) = n.wires
    assert stub.layer == "M2" and stub.points[0] == (5.25, 5.25)
    assert stub.points[1][1] == 5.25  # along M2's preferred direction
    assert 0.04 + 0.2 * stub.length >= 1.0  # pads and stub reach the area
    assert_consistent(d, result)
    assert grid_problems(d, result) == []
    for report in _checks(d, result, tmp_path):
        assert report.ok, report.summary()


_WALLS = [[3.0, 3.0, 7.5, 4.9], [3.0, 5.6, 7.5, 7.5], [3.0, 4.9, 4.9, 5.6], [5.6, 4.9, 7.5, 5.6]]  # round (5.25, 5.25)


def test_without_room_the_net_is_routed_again_without_that_stack(tmp_path):
    # M2 walled in around the stack: no stub fits there, so the tree is grown again
    # without the stack's via and takes one where M2 has room for a stub
    d = _stack(1.0, [{"rect": r, "layer": "M2"} for r in _WALLS])
    result = er.route(d)
    n = result.nets[0]
    assert n.status == "routed"
    assert all((v.x, v.y) != (5.25, 5.25) for v in n.vias)
    assert any(w.layer == "M2" for w in n.wires)
    assert_consistent(d, result)
    assert grid_problems(d, result) == []
    for report in _checks(d, result, tmp_path):
        assert report.ok, report.summary()


def test_without_room_anywhere_the_piece_stays_small_and_the_checker_says_so(tmp_path):
    # all three layers walled in around the pins: the stack is the only way, and no stub fits
    walls = [{"rect": r, "layer": lay} for r in _WALLS for lay in ("M1", "M2", "M3")]
    d = _stack(1.0, walls)
    result = er.route(d)
    n = result.nets[0]
    assert n.status == "routed" and n.wires == [] and len(n.vias) == 2
    for report in _checks(d, result, tmp_path):
        assert [(v.net, v.layer) for v in report.min_area] == [("n", "M2")]
    assert minarea.MAX_STUB >= 10


def test_a_stub_through_the_stack_when_neither_side_has_room(tmp_path):
    """M2 walls leave one free node on each side of the stack along M2's direction (and
    none across it): a stub out of the stack (one 0.5 um move: about 0.12 um^2 with the
    pads) falls short of AREA 0.15, one through it (two moves, 0.2 um^2) reaches it."""
    walls = [{"rect": [3.0, 3.0, 7.5, 4.9], "layer": "M2"}, {"rect": [3.0, 5.6, 7.5, 7.5], "layer": "M2"},
             {"rect": [3.0, 4.9, 4.3, 5.6], "layer": "M2"}, {"rect": [6.2, 4.9, 7.5, 5.6], "layer": "M2"}]
    d = _stack(0.15, walls)
    result = er.route(d)
    n = result.nets[0]
    assert n.status == "routed"
    (stub,) = n.wires
    xs = sorted(x for x, _ in stub.points)
    assert xs[0] < 5.25 < xs[-1]  # it reaches both ways from the stack
    assert_consistent(d, result)
    assert grid_problems(d, result) == []
    for report in _checks(d, result, tmp_path):
        assert report.ok, report.summary()


def _reference_short(router, sites, paths, layer, need):
    """The pieces below `need`: every run's and pin's copper merged at once."""
    import numpy as np
    import shapely
    from era_route.pins import site_copper
    from era_route.tech import merge
    w = router.tech.layers[layer].width
    geoms, cells = [], []
    for site in sites:
        for gm, centreline, lay in site_copper(router.design, site):
            if lay == layer:
                geoms.append(gm.buffer(w / 2.0, cap_style="flat") if centreline else gm)
                cells.append(np.zeros((0, 3), dtype=np.int64))
    for path in paths:
        on = np.flatnonzero(path[:, 0] == layer)
        for run in np.split(on, np.flatnonzero(np.diff(on) != 1) + 1) if len(on) else []:
            copper = minarea.run_copper(router, path, run, layer)
            if copper is not None:  # a lone node: no wire, no via
                geoms.append(copper)
                cells.append(path[run])
    if not geoms:
        return []
    merged = merge(geoms)  # (as the router merges copper: snapped, so pieces meeting edge to edge join)
    out = []
    for part in shapely.get_parts(merged):
        if part.area < need:
            own = [c for g, c in zip(geoms, cells) if g.intersects(part) and len(c)]
            out.append((round(part.area, 9), sorted(map(tuple, np.concatenate(own).tolist())) if own else []))
    return sorted(out)


def _walk(rng, shape, steps, turn):
    """A random grid path with vias (layer changes 3 in 10 steps) that keeps its direction
    but for a new one `turn` of the time; `steps` moves, or 0..23 drawn after the start."""
    import numpy as np
    from era_route.grid import DIRS
    L, R, C = shape
    node = [int(rng.integers(0, L)), int(rng.integers(2, R - 2)), int(rng.integers(2, C - 2))]
    cells, last = [tuple(node)], int(rng.integers(0, 8))
    for _ in range(int(rng.integers(0, 24)) if steps is None else steps):
        if rng.random() < 0.3:  # a via
            node[0] = node[0] + 1 if node[0] == 0 or (node[0] < L - 1 and rng.random() < 0.5) else node[0] - 1
        else:
            k = int(rng.integers(0, 8)) if rng.random() < turn else last
            r, c = node[1] + int(DIRS[k, 0]), node[2] + int(DIRS[k, 1])
            if not (0 <= r < R and 0 <= c < C):
                continue
            node[1], node[2], last = r, c, k
        cells.append(tuple(node))
    return np.array(cells, dtype=np.int64)


@pytest.mark.parametrize("seed", range(20))
def test_pieces_skip_big_copper_and_find_the_same_short_pieces(seed):
    """`_pieces` merges only the copper that is not big by itself: the pieces it finds below
    the area are those of merging everything, on random walks with vias and stacks."""
    import numpy as np
    from era_route.router import Router
    rng = np.random.default_rng(seed)
    d = _stack(0.3)
    router = Router(d)
    paths = [_walk(rng, router.shape, None, 0.2) for _ in range(int(rng.integers(1, 5)))]
    need = 0.3 * minarea.MIN_AREA_MARGIN
    got = sorted((round(p.area, 9), sorted(map(tuple, c.tolist())))
                 for p, c in minarea._pieces(router, router.sites[0], paths, 1, need) if p.area < need)
    assert got == _reference_short(router, router.sites[0], paths, 1, need)


def test_straight_length():
    import numpy as np
    rc = np.array([[1, 0, 0], [1, 0, 1], [1, 0, 2], [1, 1, 3], [1, 2, 4], [1, 3, 5], [1, 3, 6]])
    assert minarea._straight_length(rc, 0.5) == pytest.approx(3 * 0.5 * 2 ** 0.5)
    assert minarea._straight_length(rc[:1], 0.5) == 0.0


def _reference_run_copper(router, path, run, layer, cap="flat"):
    """`minarea.run_copper` as first written: every node of the run looks at both its
    neighbours along the path for a via."""
    import numpy as np
    import shapely
    from shapely.geometry import LineString, box

    from era_route.tech import shifted
    tech, g = router.tech, router.grid
    rc = path[run]
    xs, ys = g.xy(rc[:, 1], rc[:, 2])
    parts = []
    if len(rc) >= 2:
        parts.append(LineString(np.column_stack([xs, ys])).buffer(tech.layers[layer].width / 2.0, cap_style=cap,
                                                                   join_style="mitre"))
    for k, idx in enumerate(run):
        for nb in (idx - 1, idx + 1):
            if 0 <= nb < len(path) and path[nb, 0] != layer:
                lo = min(layer, int(path[nb, 0]))
                rect = tech.via(lo, router.via_alt.get((lo, int(rc[k, 1]), int(rc[k, 2])), 0)).metal(layer)
                parts.append(box(*shifted(rect, float(xs[k]), float(ys[k]))))
    return shapely.union_all(parts) if parts else None


@pytest.mark.parametrize("seed", range(12))
def test_run_copper_equals_the_node_by_node_reading(seed):
    """`run_copper` looks for vias only at a run's two ends: on random walks with vias and
    stacks, for every run and every consecutive part of one, the same geometry (to the
    coordinate, in the same order) as looking at every node's neighbours."""
    import numpy as np
    from era_route.router import Router
    rng = np.random.default_rng(100 + seed)
    router = Router(_stack(None))
    L = router.shape[0]
    path = _walk(rng, router.shape, 40, 0.3)
    checked = 0
    for layer in range(L):
        on = np.flatnonzero(path[:, 0] == layer)
        for run in np.split(on, np.flatnonzero(np.diff(on) != 1) + 1) if len(on) else []:
            for a in range(len(run)):
                for b in range(a + 1, len(run) + 1):
                    for cap in ("flat", "square"):
                        got = minarea.run_copper(router, path, run[a:b], layer, cap)
                        want = _reference_run_copper(router, path, run[a:b], layer, cap)
                        assert (got is None) == (want is None)
                        if got is not None:
                            assert got.equals_exact(want, 0.0) and got.wkb == want.wkb
                        checked += 1
    assert checked > 20
