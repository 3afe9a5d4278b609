"""Via shapes (`era_route.viashape`): a routed grid via whose pad merges with its pin into
copper too wide for the spacing beside it takes the via's other shape when that one keeps
every rule, and keeps its shape when the other would come too close to something."""

from __future__ import annotations

import era_route as er
from era_route.router import Router
from test_pin_access import assert_routed_clean
from test_route import assert_consistent, grid_problems

# M1 from a width of 1.0 needs 1.0 of spacing (0.6 below): ISPD 2018's Metal1 table, x10
TABLE = {"widths": [0, 1.0], "lengths": [0], "spacings": [[0.6], [1.0]]}
PIN = [4.35, 4.35, 5.55, 5.15]  # a 1.2 x 0.8 tab around node (5, 5)
# M1 walled in around the tab (no wire leaves it on M1): wide walls at 1.0 from the
# tab's west and south sides and from the vertical pad's top; a narrow (0.8) wall east,
# 0.9 from the tab
WEST, SOUTH, EAST = [2.0, 2.0, 3.35, 8.0], [2.0, 2.0, 8.0, 3.35], [6.45, 3.35, 7.25, 6.65]


def tab_and_via(alternates: bool = True, north: float = 6.65):
    """Net n: a tab on M1 whose only way out is a via at its node (5, 5), and a pin on M2
    far away. V1's bottom metal (1.3 x 0.7, horizontal) merges with the tab into copper
    1.2 x 1.0: wide, and 0.9 from the east wall. Its alternate V1V (vertical, 0.7 x 1.3)
    leaves the tab's copper narrow and keeps 1.0 from every wall when the north wall's
    lower edge is at `north` (6.65); at 6.35 it would come 0.7 from that wide wall."""
    via = {"name": "V1", "gds": [15, 0], "bottom": [-0.65, -0.35, 0.65, 0.35], "cut": [-0.35, -0.35, 0.35, 0.35],
           "top": [-0.35, -0.65, 0.35, 0.65]}
    if alternates:
        via["alternates"] = [{"name": "V1V", "bottom": [-0.35, -0.65, 0.35, 0.65], "cut": [-0.35, -0.35, 0.35, 0.35],
                              "top": [-0.35, -0.65, 0.35, 0.65]}]
    walls = [WEST, SOUTH, EAST, [2.0, north, 8.0, 8.0]]
    return er.load_design({
        "name": "tab", "die": [0, 0, 16, 16], "grid": {"pitch": 1.0, "origin": [0, 0]},
        "rules": {"wire_width": 0.4, "spacing": 0.6},
        "layers": [{"name": "M1", "gds": [10, 0], "spacing_table": TABLE}, {"name": "M2", "gds": [20, 0]}],
        "vias": [via],
        "obstacles": [{"rect": r, "layer": "M1"} for r in walls],
        "nets": [{"name": "n", "pins": [{"rect": PIN, "layer": "M1"}, {"at": [12.0, 12.0], "layer": "M2"}]}],
    })


def test_the_pair_via_leaves_a_problem_the_checkers_find(tmp_path):
    d = tab_and_via(alternates=False)
    result = er.route(d)
    (n,) = result.nets
    assert n.status == "routed" and n.problems == 1
    assert [(v.index, v.x, v.y, v.alt) for v in n.vias] == [(0, 5.0, 5.0, 0)]
    assert result.repair.vias_reshaped == 0
    assert_consistent(d, result)
    assert grid_problems(d, result) == []
    files = er.write_all(result, tmp_path, ["gds", "def"])
    for found in (er.check_gds(d, files["gds"]), er.check_def(d, files["def"], [files["lef"]])):
        assert [(v.layer, round(v.distance, 3), v.required) for v in found.spacing] == [("M1", 0.9, 1.0)]


def test_the_via_takes_its_narrow_shape_and_checks_clean(tmp_path):
    d = tab_and_via()
    result = er.route(d)
    (n,) = result.nets
    assert n.status == "routed" and n.problems == 0
    assert [(v.index, v.x, v.y, v.alt) for v in n.vias] == [(0, 5.0, 5.0, 1)]
    rep = result.repair
    assert (rep.vias_reshaped, rep.problems_routed, rep.problems_final) == (1, 1, 0)
    files = assert_routed_clean(d, result, tmp_path)
    assert "( 5000 5000 ) V1V" in files["def"].read_text()


def test_no_shape_that_comes_too_close_is_taken():
    result = er.route(tab_and_via(north=6.35))
    (n,) = result.nets
    assert n.status == "routed" and n.problems == 1
    assert [v.alt for v in n.vias] == [0]
    assert result.repair.vias_reshaped == 0


def test_a_ripped_net_leaves_no_shape_behind():
    """Taking a net out drops its vias' shapes: the node's next via is the pair's again."""
    d = tab_and_via()
    router = Router(d)
    router.route_net(0)
    from era_route.viashape import reshape_vias
    assert reshape_vias(router) == (1, 1, 0) and router.via_alt == {(0, 5, 5): 1}
    router._uncommit(0)
    assert router.via_alt == {}


def test_clearance_reads_end_of_line_both_ways():
    """`_clear` on M1 (spacing 0.6; end-of-line 1.0 in front of edges under 0.5, within 0.1)
    beside a 0.4 um bar whose top edge is a line end: metal 0.8 above that end is in its
    front; the same 0.8 off to the side is not, nor is metal whose long side faces the bar
    at 0.8; metal whose own short edge faces the bar at 0.8 has the bar in its front."""
    from era_route.viashape import _clear

    d = er.load_design({
        "name": "eol", "die": [0, 0, 16, 16], "grid": {"pitch": 1.0, "origin": [0, 0]},
        "rules": {"wire_width": 0.4, "spacing": 0.6},
        "layers": [{"name": "M1", "gds": [10, 0], "end_of_line": {"spacing": 1.0, "width": 0.5, "within": 0.1}},
                   {"name": "M2", "gds": [20, 0]}],
        "vias": [{"name": "V1", "gds": [15, 0], "size": 0.4}],
        "obstacles": [{"rect": [8.0, 2.0, 8.4, 6.0], "layer": "M1"}],
        "nets": [{"name": "n", "pins": [{"at": [1.0, 12.0], "layer": "M1"}, {"at": [3.0, 12.0], "layer": "M1"}]}],
    })
    router = Router(d)
    assert not _clear(router, 0, 0, (8.0, 6.8, 8.4, 7.5))  # above the bar's end, in its front
    assert _clear(router, 0, 0, (9.2, 6.8, 9.6, 7.5))  # beside the front: 0.8 of plain spacing
    assert _clear(router, 0, 0, (9.2, 3.0, 9.6, 4.0))  # its long side faces the bar
    assert not _clear(router, 0, 0, (9.2, 3.0, 10.2, 3.4))  # its short edge faces the bar at 0.8
    assert not _clear(router, 0, 0, (8.9, 3.0, 9.3, 4.0))  # 0.5 from the bar: under the spacing
