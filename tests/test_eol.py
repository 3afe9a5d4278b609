"""End-of-line spacing honoured by the router (LEF ``SPACING s ENDOFLINE w WITHIN d``).

The router keeps foreign copper out of the fronts of every via pad's line ends and of every
pin's (`tech.eol_fronts`, `raster.via_keepouts`, `pins.pin_fronts`); the independent checker
judges the written GDS and DEF. The same designs routed by a router that is not told the
rule (the rule dropped from the layers) do break it, so the tests can fail.
"""

from __future__ import annotations

import copy
import random
from dataclasses import replace

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from shapely.geometry import box

import era_route as er
from designgen import designs as random_designs
from era_route.model import EndOfLine
from era_route.pins import _polygon_fronts
from era_route.raster import EOL_SHRINK, Stencils, path_halo
from era_route.tech import Tech, eol_fronts
from test_raster import paths as raster_paths
from test_route import assert_consistent, grid_problems

EOL1 = {"spacing": 0.09, "width": 0.09, "within": 0.025}
EOL2 = {"spacing": 0.1, "width": 0.1, "within": 0.035}


def dense_design(seed: int, n_nets: int = 24, size: float = 6.0) -> dict:
    """An ispd18-like three-layer design: narrow wires, rectangular via pads whose short
    sides are line ends, end-of-line rules on every layer, thin rect pins close together."""
    rng = random.Random(seed)
    used: list[tuple[float, float]] = []
    nets = []
    for _ in range(2000):
        if len(nets) == n_nets:
            break
        pins = []
        for _ in range(rng.choice([2, 2, 3])):
            for _ in range(50):
                x, y = round(rng.uniform(0.4, size - 0.4), 2), round(rng.uniform(0.4, size - 0.4), 2)
                if all(abs(x - a) > 0.4 or abs(y - b) > 0.4 for a, b in used):
                    used.append((x, y))
                    pins.append({"layer": rng.choice(["M1", "M1", "M2"]),
                                 "rect": [round(x - 0.03, 3), round(y - 0.1, 3), round(x + 0.03, 3), round(y + 0.1, 3)]})
                    break
        if len(pins) >= 2:
            nets.append({"name": f"n{len(nets)}", "pins": pins})
    pad_h, pad_v = [-0.065, -0.035, 0.065, 0.035], [-0.035, -0.065, 0.035, 0.065]
    cut = [-0.035, -0.035, 0.035, 0.035]
    return {
        "name": "eol", "units": "um", "die": [0, 0, size, size], "grid": {"pitch": 0.05, "fine": True},
        "rules": {"wire_width": 0.06, "spacing": 0.06, "via_cost": 2},
        "layers": [{"name": "M1", "gds": [1, 0], "width": 0.06, "spacing": 0.06, "end_of_line": EOL1},
                   {"name": "M2", "gds": [2, 0], "width": 0.07, "spacing": 0.07, "end_of_line": EOL2},
                   {"name": "M3", "gds": [3, 0], "width": 0.07, "spacing": 0.07, "end_of_line": EOL2}],
        "vias": [{"name": "V12", "gds": [11, 0], "bottom": pad_h, "cut": cut, "top": pad_v},
                 {"name": "V23", "gds": [12, 0], "bottom": pad_v, "cut": cut, "top": pad_h}],
        "obstacles": [], "nets": nets,
    }


def checks(design, result, out):
    er.write_all(result, out, ["gds", "def"])
    failed = [n.name for n in result.failed]
    return (er.check_gds(design, out / f"{design.name}.gds", failed_nets=failed),
            er.check_def(design, out / f"{design.name}.def", [out / f"{design.name}.lef"], failed_nets=failed))


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_dense_design_routes_clean_with_end_of_line(tmp_path, seed):
    design = er.load_design(dense_design(seed))
    result = er.route(design)
    assert_consistent(design, result)
    assert grid_problems(design, result) == []
    assert len(result.failed) == 0
    gds, def_ = checks(design, result, tmp_path)
    assert gds.ok, gds.summary()
    assert def_.ok, def_.summary()


def test_the_same_designs_break_the_rule_when_the_router_ignores_it(tmp_path):
    """The check of the test above can fail: routed without the rule, these designs have
    vias whose line ends face other nets' copper (checked against the rule)."""
    found = 0
    for seed in (1, 2, 3):
        d = dense_design(seed)
        blind = copy.deepcopy(d)
        for layer in blind["layers"]:
            del layer["end_of_line"]
        result = er.route(er.load_design(blind))
        out = tmp_path / str(seed)
        out.mkdir()
        er.write_all(result, out, ["gds", "def"])
        design = er.load_design(d)
        rep = er.check_def(design, out / "eol.def", [out / "eol.lef"], failed_nets=[n.name for n in result.failed])
        assert not rep.shorts and not rep.spacing
        found += len(rep.end_of_line)
    assert found > 0


FUZZ = settings(max_examples=10, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@FUZZ
@given(random_designs(max_obstacles=4, max_polygons=2, max_nets=7, size=(15, 35), per_layer=True, eol=True))
def test_random_designs_with_end_of_line_route_clean(tmp_path_factory, d):
    design = er.load_design(d)
    result = er.route(design)
    assert grid_problems(design, result) == []
    gds, def_ = checks(design, result, tmp_path_factory.mktemp("e"))
    assert gds.ok, gds.summary()
    assert def_.ok, def_.summary()


#: `benchmarks/drc_agree.py --eol` designs whose stubs made line ends no one kept clear: an
#: L-shaped stub's short last piece, whose half width sticks out past the first piece's flush
#: end (55, 145), a wire leaving its node back over the stub (66, 69), and an obstacle in front
#: of such an end (132)
STUB_SEEDS = [55, 66, 69, 132, 145]


def _stub_design(seed: int):
    from designgen import random_design
    return er.load_design(random_design(seed=seed, size=(30, 50), max_nets=14, per_layer=True, max_polygons=2,
                                        eol=True))


@pytest.mark.parametrize("seed", STUB_SEEDS)
def test_stub_line_ends_keep_their_fronts_clear(tmp_path, seed):
    """The line ends of a pin's stub (its far end and the tab of a short second piece) are
    reserved like the pin's own fronts (`pins._stub_fronts`), and a stub is taken only where
    foreign copper already there leaves them clear (`StubClearance._stub_fronts_clear`)."""
    design = _stub_design(seed)
    result = er.route(design)
    assert grid_problems(design, result) == []
    gds, def_ = checks(design, result, tmp_path)
    assert gds.ok, gds.summary()
    assert def_.ok, def_.summary()


def test_stub_line_ends_break_the_rule_unreserved(tmp_path, monkeypatch):
    """The test above can fail: without the stubs' fronts these designs break the rule."""
    from era_route import pins
    monkeypatch.setattr(pins, "_stub_fronts", lambda design, site, eol: [])
    monkeypatch.setattr(pins.StubClearance, "_stub_fronts_clear", lambda self, layer, pts, net: True)
    found = 0
    for seed in STUB_SEEDS:
        design = _stub_design(seed)
        result = er.route(design)
        out = tmp_path / str(seed)
        out.mkdir()
        gds, _ = checks(design, result, out)
        assert not gds.shorts and not gds.spacing
        found += len(gds.end_of_line)
    assert found >= 4


# --------------------------------------------------------------------------- the fronts


def test_eol_fronts_of_a_rectangle():
    rule = EndOfLine(0.09, 0.09, 0.025)
    # a 0.13 x 0.07 pad: its left and right sides (0.07 < 0.09) are line ends
    assert eol_fronts((0.0, 0.0, 0.13, 0.07), rule) == [(-0.09, -0.025, 0.0, 0.095), (0.13, -0.025, 0.22, 0.095)]
    assert len(eol_fronts((0.0, 0.0, 0.06, 0.06), rule)) == 4
    assert eol_fronts((0.0, 0.0, 0.2, 0.2), rule) == []
    assert eol_fronts((0.0, 0.0, 0.06, 0.06), None) == []
    f = eol_fronts((0.0, 0.0, 0.13, 0.07), rule, shrink=0.001)[0]
    assert f == pytest.approx((-0.089, -0.024, -0.001, 0.094))


def test_polygon_fronts_are_the_line_ends_of_the_union():
    rule = EndOfLine(0.09, 0.09, 0.025)
    ell = shapely.union_all([box(0, 0, 0.06, 1), box(0, 0, 1, 0.06)])  # an L of two 0.06 arms
    got = sorted(tuple(round(v, 6) for v in f) for f in _polygon_fronts(ell, rule, 0.0))
    assert got == [(-0.025, 1.0, 0.085, 1.09), (1.0, -0.025, 1.09, 0.085)]  # the two arm ends only
    # a T: the stem's end and both ends of the bar; the inner corners are not line ends
    tee = shapely.union_all([box(0, 0, 1, 0.06), box(0.47, 0, 0.53, 0.5)])
    assert len(_polygon_fronts(tee, rule, 0.0)) == 3


def test_via_stencil_keeps_a_foreign_wire_out_of_its_front():
    """A routed via with a 0.13 x 0.07 pad on M1 (pitch 0.01): a foreign M1 node straight
    ahead of the pad's right side is blocked up to the front's depth plus half a wire, and
    free beyond; without the rule only the spacing holds it off."""
    design = er.load_design(dense_design(1, n_nets=2))
    tech = Tech.of(design)
    st = Stencils.of(tech, 0.01)
    plain = Stencils.of(replace(tech, layers=tuple(replace(ly, end_of_line=None) for ly in tech.layers)), 0.01)
    ahead = lambda s: {int(dc) for dr, dc in s.vias[0][0].nodes.tolist() if dr == 0 and dc > 0}
    # pad edge at 0.065; front to 0.065 + 0.09 = 0.155; a wire of half width 0.03 must stay at
    # > 0.155 + 0.03 = 0.185 (node 19 free, 18 blocked); plain spacing: 0.065 + 0.06 + 0.03 = 0.155
    assert max(ahead(st)) == 18
    assert max(ahead(plain)) == 15
    # beside the pad (lateral), the front reaches only `within` beyond the side: no change there
    side = lambda s: {int(dr) for dr, dc in s.vias[0][0].nodes.tolist() if dc == 0 and dr > 0}
    assert side(st) == side(plain)


def test_shrink_makes_touching_legal():
    """A front's tests flag overlap only: copper that abuts a front is legal (as the checker
    says, which ignores intersections of no area)."""
    assert EOL_SHRINK > 0
    f = box(*eol_fronts((0.0, 0.0, 0.13, 0.07), EndOfLine(0.09, 0.09, 0.025), EOL_SHRINK)[1])
    touching = box(0.22, 0.0, 0.3, 0.07)  # starts where the front ends
    assert shapely.distance(f, touching) >= EOL_SHRINK - 1e-12
    assert np.isclose(shapely.distance(f, touching), EOL_SHRINK)


def _eol_tech(eol: bool):
    d = {"name": "t", "units": "um", "die": [0, 0, 7, 7], "grid": {"pitch": 1.0},
         "rules": {"wire_width": 0.4, "spacing": 0.4, "via_cost": 1},
         "layers": [{"name": f"M{i}", "gds": [i, 0]} for i in (1, 2, 3)],
         "vias": [{"name": "V1", "gds": [11, 0], "size": 0.45}, {"name": "V2", "gds": [12, 0], "size": 0.45}],
         "nets": [{"name": "a", "pins": [{"at": [0.5, 0.5]}, {"at": [6.5, 6.5]}]}]}
    if eol:
        for layer in d["layers"]:
            layer["end_of_line"] = {"spacing": 0.9, "width": 0.5, "within": 0.1}
    return Tech.of(er.load_design(d))


@pytest.mark.nojit
@settings(max_examples=60, deadline=None)
@given(raster_paths())
def test_stamp_path_equals_path_halo_with_end_of_line(path):
    """The Numba stamping blocks exactly what path_halo lists with end-of-line fronts (via
    pads and flat wire ends), and at least what it blocks without the rule."""
    from era_route.halo import stamp_path

    shape = (3, 7, 7)
    S = Stencils.of(_eol_tech(True), 1.0)
    halo = path_halo(path, S, shape)
    want_b = np.zeros(shape, dtype=bool)
    want_b.reshape(-1)[halo.nodes] = True
    want_f = np.zeros(shape, dtype=np.uint16)
    np.bitwise_or.at(want_f.reshape(-1), halo.move_index, (1 << halo.move_k).astype(np.uint16))
    b, f = np.zeros(shape, dtype=bool), np.zeros(shape, dtype=np.uint16)
    stamp_path(np.array(path), S, b, f, b.copy(), f.copy())
    assert np.array_equal(b, want_b) and np.array_equal(f, want_f)
    plain = path_halo(path, Stencils.of(_eol_tech(False), 1.0), shape)
    assert set(plain.nodes.tolist()) <= set(halo.nodes.tolist())
    assert set(zip(plain.move_index.tolist(), plain.move_k.tolist())) <= set(zip(halo.move_index.tolist(),
                                                                                 halo.move_k.tolist()))


def test_flat_wire_end_front_blocks_straight_ahead():
    """A wire (w 0.4, s 0.4, EOL 0.9 / width 0.5 / within 0.1, pitch 1) ending flat at node
    (3, 3) after moving east: its front runs 0.9 ahead, 0.3 to each side. The node straight
    ahead (a foreign disc from 0.8) and a via there (pad from 0.775) are banned by the front
    only; plain spacing (0.8 centre to centre, 0.4 to the pad) allows both. Two ahead, and
    one ahead beside the front, stay free. The other end (3, 1) faces west."""
    shape = (3, 7, 7)
    path = [(0, 3, 1), (0, 3, 2), (0, 3, 3)]
    eol = path_halo(path, Stencils.of(_eol_tech(True), 1.0), shape)
    plain = path_halo(path, Stencils.of(_eol_tech(False), 1.0), shape)
    idx = lambda l, r, c: int(np.ravel_multi_index((l, r, c), shape))
    via_up = lambda h, i: any(a == i and k == 8 for a, k in zip(h.move_index.tolist(), h.move_k.tolist()))
    for c in (4, 0):  # ahead of the east end, ahead of the west end
        assert idx(0, 3, c) in set(eol.nodes.tolist()) and idx(0, 3, c) not in set(plain.nodes.tolist())
        assert via_up(eol, idx(0, 3, c)) and not via_up(plain, idx(0, 3, c))
    assert idx(0, 3, 5) not in set(eol.nodes.tolist())
    assert idx(0, 5, 4) not in set(eol.nodes.tolist())


def test_a_pin_front_leaves_the_neighbour_pins_own_nodes_free():
    """A's thin pin ends 0.065 um below B's pin (legal spacing, inside A's 0.09 EOL front).
    B's node at (1.0, 1.4) is in A's front, but a wire there stays inside B's own pin: A's
    reservation leaves it to B. A node just beside B's pin, as deep in the front, is kept."""
    from era_route.grid import GridGeometry
    from era_route.pins import pin_reservations
    from era_route.router import Router

    d = dense_design(1, n_nets=0)
    d["grid"] = {"pitch": 0.05, "origin": [0.0, 0.0], "fine": True}
    d["die"] = [0, 0, 3, 3]
    d["nets"] = [{"name": "A", "pins": [{"layer": "M1", "rect": [0.97, 1.0, 1.03, 1.3]},
                                        {"layer": "M1", "rect": [2.47, 0.2, 2.53, 0.5]}]},
                 {"name": "B", "pins": [{"layer": "M1", "rect": [0.97, 1.365, 1.03, 1.5]},
                                        {"layer": "M1", "rect": [2.47, 2.2, 2.53, 2.5]}]}]
    design = er.load_design(d)
    router = Router(design)
    grid = router.grid
    assert isinstance(grid, GridGeometry)
    (nodes_a, _, _), _ = pin_reservations(design, grid, router.sites)
    flat = lambda x, y: int(np.ravel_multi_index((0, *grid.nearest(x, y)), grid.shape))
    assert grid.xy(*grid.nearest(1.0, 1.4)) == pytest.approx((1.0, 1.4))
    assert flat(1.0, 1.4) not in set(nodes_a.tolist())
    assert flat(1.05, 1.4) in set(nodes_a.tolist())
    result = er.route(design)
    assert not result.failed


def test_a_via_whose_line_ends_lie_inside_its_own_pin_has_no_front():
    """B's via at (1.07, 1.0) on its own 0.07 um tall pin: the M1 pad's short sides (at
    1.005 and 1.135) lie inside B's pin, so merged with it the via has no line end there,
    and A's pin 0.08 um right of the pad (0.1 um tall, so its own side is no line end),
    inside the 0.09 um front the bare pad would have, does not ban it. At (1.09, 1.0) the
    pad's right side sticks out of B's pin: its front applies and A's pin bans it."""
    from era_route.grid import UP
    from era_route.pins import pin_reservations
    from era_route.router import Router

    d = dense_design(1, n_nets=0)
    d["grid"] = {"pitch": 0.01, "origin": [0.0, 0.0], "fine": True}
    d["die"] = [0, 0, 3, 3]
    d["nets"] = [{"name": "A", "pins": [{"layer": "M1", "rect": [1.215, 0.95, 1.515, 1.05]},
                                        {"layer": "M1", "rect": [2.5, 2.5, 2.56, 2.7]}]},
                 {"name": "B", "pins": [{"layer": "M1", "rect": [0.85, 0.965, 1.15, 1.035]},
                                        {"layer": "M1", "rect": [0.3, 0.3, 0.36, 0.5]}]}]
    design = er.load_design(d)
    router = Router(design)
    grid = router.grid
    (_, mflat, mbits), _ = pin_reservations(design, grid, router.sites)
    banned = {int(f) for f, k in zip(mflat.tolist(), mbits.tolist()) if k == UP}
    at = lambda x: int(np.ravel_multi_index((0, *grid.nearest(x, 1.0)), grid.shape))
    assert at(1.07) not in banned
    assert at(1.09) in banned
