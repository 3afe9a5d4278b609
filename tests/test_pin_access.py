"""Pin access: a pin that no grid node of its layer can reach (no node inside it that a
wire end may take, and no stub clear of its neighbours) is reached by a pin-access via on
the pin, off the grid, and a stub on the layer above. Checked by the independent checker
on GDS and DEF."""

from __future__ import annotations

import era_route as er
from era_route.router import Router
from test_route import assert_consistent, grid_problems


def crowded():
    """Three tall M1 pads side by side at the M1 spacing, between the grid columns: no node
    lies inside any of them; the outer two reach a node outside by an M1 stub, the middle
    one (pad a) has no M1 stub clear of its neighbours."""
    pads = {"c": [10.02, 6.0, 10.32, 15.0], "a": [10.62, 6.0, 10.9, 15.0], "b": [11.2, 6.0, 11.48, 15.0]}
    far = {"c": [2.5, 20.5], "a": [20.5, 20.5], "b": [20.5, 2.5]}
    return er.load_design({
        "name": "crowded", "die": [0, 0, 24, 24], "grid": {"pitch": 1.0},
        "rules": {"wire_width": 0.2, "spacing": 0.3},
        "layers": [{"name": "M1", "gds": [10, 0]}, {"name": "M2", "gds": [20, 0]}],
        "vias": [{"name": "V1", "gds": [15, 0], "size": 0.2}],
        "nets": [{"name": n, "pins": [{"rect": pads[n], "layer": "M1"}, {"at": far[n], "layer": "M2"}]}
                 for n in ("a", "b", "c")],
    })


def test_crowded_pads_are_reached_by_access_vias(tmp_path):
    d = crowded()
    router = Router(d)
    vias = {d.nets[i].name: site.via for i, sites in enumerate(router.sites) for site in sites if site.via}
    assert vias == {"a": (0, 10.76, 10.5)}  # at the pad's centre (x off the grid), entered from M2
    assert all(site.stub is not None for sites in router.sites for site in sites if site.pin.rect)
    result = er.route(d)
    assert [n.status for n in result.nets] == ["routed"] * 3
    assert_consistent(d, result)
    assert grid_problems(d, result) == []
    files = er.write_all(result, tmp_path, ["gds", "def"])
    gds = er.check_gds(d, files["gds"])
    assert gds.ok, gds.summary()
    dr = er.check_def(d, files["def"], [files["lef"]])
    assert dr.ok, dr.summary()
