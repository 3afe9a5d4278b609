"""Minimum area (LEF AREA, `layers[i].min_area`): a via stack through a layer with a
minimum area leaves only two via pads there; the router grows such a piece by a stub on
the grid, and the independent checker, on GDS and DEF, finds no violation."""

from __future__ import annotations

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
