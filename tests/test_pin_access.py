"""Pin access: a pin that no grid node of its layer can reach (no node inside it that a
wire end may take, and no stub clear of its neighbours) is reached by a pin-access via on
the pin, off the grid, and a stub on the layer above. Checked by the independent checker
on GDS and DEF."""

from __future__ import annotations

import era_route as er
from era_route.router import Router
from test_route import assert_consistent, grid_problems


def assert_routed_clean(d, result, tmp_path) -> dict:
    """The routed result is consistent and grid-valid, and its GDS and DEF both check clean
    with the native checker; returns the written files."""
    assert_consistent(d, result)
    assert grid_problems(d, result) == []
    files = er.write_all(result, tmp_path, ["gds", "def"])
    gds = er.check_gds(d, files["gds"])
    assert gds.ok, gds.summary()
    dr = er.check_def(d, files["def"], [files["lef"]])
    assert dr.ok, dr.summary()
    return files


def crowded(y0: float = 6.0, y1: float = 15.0, min_area: float | None = None):
    """Three tall M1 pads side by side at the M1 spacing, between the grid columns: no node
    lies inside any of them; the outer two reach a node outside by an M1 stub, the middle
    one (pad a) has no M1 stub clear of its neighbours. The pads span y0..y1; `min_area`
    is M1's minimum area."""
    pads = {"c": [10.02, y0, 10.32, y1], "a": [10.62, y0, 10.9, y1], "b": [11.2, y0, 11.48, y1]}
    far = {"c": [2.5, 20.5], "a": [20.5, 20.5], "b": [20.5, 2.5]}
    m1 = {"name": "M1", "gds": [10, 0]} if min_area is None else {"name": "M1", "gds": [10, 0], "min_area": min_area}
    return er.load_design({
        "name": "crowded", "die": [0, 0, 24, 24], "grid": {"pitch": 1.0},
        "rules": {"wire_width": 0.2, "spacing": 0.3},
        "layers": [m1, {"name": "M2", "gds": [20, 0]}],
        "vias": [{"name": "V1", "gds": [15, 0], "size": 0.2}],
        "nets": [{"name": n, "pins": [{"rect": pads[n], "layer": "M1"}, {"at": far[n], "layer": "M2"}]}
                 for n in ("a", "b", "c")],
    })


def test_crowded_pads_are_reached_by_access_vias(tmp_path):
    d = crowded()
    router = Router(d)
    vias = {d.nets[i].name: site.via for i, sites in enumerate(router.sites) for site in sites if site.via}
    assert vias == {"a": (0, 10.76, 10.5, 0)}  # at the pad's centre (x off the grid), entered from M2
    assert all(site.stub is not None or site.stubs for sites in router.sites for site in sites if site.pin.rect)
    result = er.route(d)
    assert [n.status for n in result.nets] == ["routed"] * 3
    assert_routed_clean(d, result, tmp_path)


def _tall_pad():
    """Net c: a tall M1 pad between the grid columns (x 9.55..9.85; nodes at x = 9.5 and
    10.5), and a point pin to its north."""
    return er.load_design({
        "name": "tall", "die": [0, 0, 24, 24], "grid": {"pitch": 1.0},
        "rules": {"wire_width": 0.2, "spacing": 0.3},
        "layers": [{"name": "M1", "gds": [10, 0]}, {"name": "M2", "gds": [20, 0]}],
        "vias": [{"name": "V1", "gds": [15, 0], "size": 0.2}],
        "nets": [{"name": "c", "pins": [{"rect": [9.55, 6.0, 9.85, 15.0], "layer": "M1"},
                                        {"at": [9.5, 21.5], "layer": "M1"}]}],
    })


def test_a_narrow_tall_pad_is_entered_beside_the_row_the_wire_comes_from(tmp_path):
    """A tall M1 pad between the grid columns (x 9.55..9.85; nodes at x = 9.5 and 10.5)
    holds no node: it is entered from the side, by a stub (0.05 um, within half the wire
    width) beside every row it spans, not by one stub at its lowest row. The net, coming
    from the north, takes the entry at the pad's top row and does not run down along the
    pad's side (with one entry at the bottom it would: a wire beside its own pin, merged
    with it into copper wider than either); the result checks clean in GDS and DEF."""
    d = _tall_pad()
    router = Router(d)
    site = router.sites[0][0]
    assert site.stub is None and len(site.stubs) == len(site.nodes) == 9  # rows y = 6.5 .. 14.5
    assert sorted(router.grid.xy(site.nodes[:, 1], site.nodes[:, 2])[1]) == [6.5 + k for k in range(9)]
    assert all(a == (9.55, b[1]) and b[0] == 9.5 for a, b in site.stubs)  # straight, 0.05 long
    result = er.route(d)
    (net,) = result.nets
    assert net.status == "routed"
    assert [w.points for w in net.wires if w.stub] == [((9.55, 14.5), (9.5, 14.5))]  # the top row's
    beside = [w for w in net.wires if not w.stub and any(y < 14.5 for _, y in w.points)]
    assert beside == []
    assert_routed_clean(d, result, tmp_path)


def test_site_copper_is_kept_on_its_site_and_a_used_site_builds_its_own():
    """`site_copper` answers from the site after its first call; `used_sites` makes a new
    site per entry taken (one stub), whose copper is built for it, not copied."""
    import dataclasses

    from era_route.pins import _site_copper, site_copper, used_sites
    d = _tall_pad()
    router = Router(d)
    sites = router.sites[0]
    for site in sites:
        first = site_copper(d, site)
        assert site_copper(d, site) is first
        fresh = _site_copper(d, site)
        assert [(on, c) for _, c, on in first] == [(on, c) for _, c, on in fresh]
        assert all(a.equals(b) for (a, _, _), (b, _, _) in zip(first, fresh))
    tall = sites[0]
    assert len(site_copper(d, tall)) == 1 + 9  # the pad and every side entry's stub
    (used,) = used_sites([tall], [tall.nodes[3:4]])
    assert used is not tall and len(site_copper(d, used)) == 2  # the pad and the one stub taken
    assert dataclasses.replace(tall, stubs=())._copper is None


def test_an_access_via_on_a_pad_below_the_minimum_area_gets_a_patch(tmp_path):
    """Pad a (0.28 x 1 um) and its access via's bottom metal fall short of M1's minimum
    area of 0.5 um^2: a straight M1 wire from the via's centre makes the area up, along the
    via's side, clear of pads b and c; both checkers then find no violation. Without the
    patch the checkers report the pad."""
    d = crowded(9.0, 10.0, min_area=0.5)
    router = Router(d)
    (site,) = [s for s in router.sites[0] if s.via is not None]
    assert site.patch is not None and site.patch[0] == (site.via[1], site.via[2])
    (x0, y0), (x1, y1) = site.patch
    assert x0 == x1 and abs(y1 - y0) <= 2.0  # along the via's side: vertical
    result = er.route(d)
    assert [n.status for n in result.nets] == ["routed"] * 3
    net_a = next(n for n in result.nets if n.name == "a")
    patch = [w for w in net_a.wires if w.layer == "M1" and w.stub]
    assert [w.points for w in patch] == [site.patch]
    pad = 0.28 * 1.0
    beyond = max(abs(y1 - y0) - 0.5, 0.0)  # the part outside the pad, 0.2 wide
    assert pad + 0.2 * beyond >= 0.5
    assert_routed_clean(d, result, tmp_path)
    # the same layout without the patch: the pad is reported, in both checks
    net_a.wires = [w for w in net_a.wires if not (w.layer == "M1" and w.stub)]
    files = er.write_all(result, tmp_path / "bare", ["gds", "def"])
    assert [v.net for v in er.check_gds(d, files["gds"]).min_area] == ["a"]
    assert [v.net for v in er.check_def(d, files["def"], [files["lef"]]).min_area] == ["a"]


def walled_in(alternates: bool, pocket: bool = False):
    """Pad a holds a column of grid nodes, but every move out of them is blocked: the columns
    beside it by its neighbours c and b, the nodes above and below by obstacles, and the via
    up by V1's wide bottom metal, which would come too close to c and b. V1's alternate
    shape V1V runs along the pad and fits inside it. With `pocket`, the obstacle below the
    pad sits one node lower: a wire can leave the pad into that node, and no further."""
    pads = {"c": [9.75, 4.0, 10.05, 17.0], "a": [10.35, 6.0, 10.65, 15.0], "b": [10.95, 4.0, 11.25, 17.0]}
    far = {"c": [2.5, 20.5], "a": [20.5, 20.5], "b": [20.5, 2.5]}
    via = {"name": "V1", "gds": [15, 0], "bottom": [-0.35, -0.1, 0.35, 0.1], "cut": [-0.1, -0.1, 0.1, 0.1],
           "top": [-0.1, -0.1, 0.1, 0.1]}
    if alternates:
        via["alternates"] = [{"name": "V1V", "bottom": [-0.1, -0.35, 0.1, 0.35], "cut": [-0.1, -0.1, 0.1, 0.1],
                              "top": [-0.1, -0.35, 0.1, 0.35]}]
    return er.load_design({
        "name": "walled", "die": [0, 0, 24, 24], "grid": {"pitch": 1.0},
        "rules": {"wire_width": 0.2, "spacing": 0.3},
        "layers": [{"name": "M1", "gds": [10, 0]}, {"name": "M2", "gds": [20, 0]}],
        "vias": [via],
        "obstacles": [{"rect": [10.2, 3.0, 10.8, 4.7] if pocket else [10.2, 4.0, 10.8, 5.7], "layer": "M1"}, {"rect": [10.2, 15.3, 10.8, 17.0], "layer": "M1"}],
        "nets": [{"name": n, "pins": [{"rect": pads[n], "layer": "M1"}, {"at": far[n], "layer": "M2"}]}
                 for n in ("a", "b", "c")],
    })


def test_walled_in_pad_is_reached_by_an_alternate_via(tmp_path):
    plain = walled_in(False)
    router = Router(plain)
    a = router.sites[0][0]
    assert a.via is None and len(a.nodes) == 9  # no via shape fits: its nodes stay, walled in
    assert router._walled_in_sites() == [(0, 0)]
    res = {n.name: n for n in er.route(plain, ripup=False).nets}
    assert [res[n].status for n in "abc"] == ["failed", "routed", "routed"]
    assert "no path" in res["a"].reason

    d = walled_in(True)
    router = Router(d)
    a = router.sites[0][0]
    assert a.via == (0, 10.5, 10.5, 1) and a.layer == 1  # V1V at the pad's centre, entered from M2
    assert router._walled_in_sites() == []
    result = er.route(d)
    assert [n.status for n in result.nets] == ["routed"] * 3
    net_a = next(n for n in result.nets if n.name == "a")
    assert [v.alt for v in net_a.vias] == [1] + [0] * (len(net_a.vias) - 1)
    assert_consistent(d, result)
    assert grid_problems(d, result) == []
    files = er.write_all(result, tmp_path, ["gds", "def"])
    lef = files["lef"].read_text()
    assert "VIA V1V\n" in lef and "VIA V1 DEFAULT" in lef
    assert "( 10500 10500 ) V1V" in files["def"].read_text()
    gds = er.check_gds(d, files["gds"])
    assert gds.ok, gds.summary()
    dr = er.check_def(d, files["def"], [files["lef"]])
    assert dr.ok, dr.summary()


def test_a_pad_whose_only_exit_is_a_pocket_is_reached_by_an_access_via(tmp_path):
    """A step out of pad a is free, into a node walled in on every other side: the bounded
    search from the pad exhausts that pocket, so a gets its access via (V1V) and routes."""
    d = walled_in(True, pocket=True)
    router = Router(d)
    row, col = router.grid.nearest(10.5, 5.5)
    assert not router.searcher.blocked[0, row, col] and router.searcher.blocked[0, row - 1, col]
    a = router.sites[0][0]
    assert a.via == (0, 10.5, 10.5, 1) and a.layer == 1
    result = er.route(d)
    assert [n.status for n in result.nets] == ["routed"] * 3
    assert_routed_clean(d, result, tmp_path)


def test_alternate_via_shapes_are_validated():
    import copy

    import pytest

    from era_route.model import ViaShape
    from era_route.tech import Tech

    good = walled_in(True)
    assert Tech.of(good).via(0, 1).name == "V1V" and [v.alt for v in Tech.of(good).shapes(0)] == [0, 1]
    assert good.vias[0].alternates == (ViaShape("V1V", (-0.1, -0.35, 0.1, 0.35), (-0.1, -0.1, 0.1, 0.1),
                                                (-0.1, -0.35, 0.1, 0.35)),)
    raw = {"name": "v", "die": [0, 0, 10, 10], "grid": {"pitch": 1.0}, "rules": {"wire_width": 0.2, "spacing": 0.3},
           "layers": [{"name": "M1", "gds": [10, 0]}, {"name": "M2", "gds": [20, 0]}],
           "vias": [{"name": "V1", "gds": [15, 0], "size": 0.2,
                     "alternates": [{"name": "V1V", "bottom": [-0.1, -0.35, 0.1, 0.35], "cut": [-0.1, -0.1, 0.1, 0.1],
                                     "top": [-0.1, -0.35, 0.1, 0.35]}]}],
           "nets": [{"name": "n", "pins": [{"at": [1.5, 1.5]}, {"at": [8.5, 8.5]}]}]}
    er.load_design(raw)
    for edit, path, words in [
        (lambda a: a.update(bottom=[-0.05, -0.35, 0.05, 0.35]), "vias[0].alternates[0].bottom", "narrower"),
        (lambda a: a.update(name="M2"), "vias[0].alternates[0].name", "also used"),
        (lambda a: a.update(name="V1"), "vias[0].alternates[0].name", "also used"),
        (lambda a: a.update(cut=[-0.2, -0.2, 0.2, 0.2]), "vias[0].alternates[0].cut", "not inside"),
        (lambda a: a.pop("top"), "vias[0].alternates[0].top", "missing"),
    ]:
        bad = copy.deepcopy(raw)
        edit(bad["vias"][0]["alternates"][0])
        with pytest.raises(er.DesignError) as e:
            er.load_design(bad)
        assert str(e.value).startswith(path + ":") and words in str(e.value), str(e.value)


def test_cut_clear_finds_every_cut_closer_than_the_spacing():
    """`StubClearance.cut_clear` looks only at the cells near a cut (a dict of cells, not a
    list of every access via chosen): the same answer as measuring to every cut of the pair."""
    import random

    import shapely
    from shapely.geometry import box

    from era_route.pins import StubClearance
    d = er.load_design({
        "name": "cuts", "die": [0, 0, 40, 40], "grid": {"pitch": 0.5},
        "rules": {"wire_width": 0.2, "spacing": 0.2},
        "layers": [{"name": "M1", "gds": [10, 0]}, {"name": "M2", "gds": [20, 0]}],
        "vias": [{"name": "V1", "gds": [15, 0], "size": 0.2}],
        "nets": [{"name": "a", "pins": [{"at": [1.25, 1.25], "layer": "M1"}, {"at": [3.25, 1.25], "layer": "M1"}]}],
    })
    foreign = StubClearance(d)
    rng = random.Random(7)
    placed, seen = [], set()
    for n in range(300):
        x, y = rng.uniform(0, 40), rng.uniform(0, 40)
        cut, pair = box(x - 0.1, y - 0.1, x + 0.1, y + 0.1), rng.randrange(2)
        for spacing in (0.0, 0.3, 2.5, 9.0):
            want = spacing <= 0 or all(p != pair or shapely.distance(cut, c) >= spacing - foreign.TOL
                                       for p, c in placed)
            assert foreign.cut_clear(pair, cut, spacing) == want
            seen.add((spacing, want))
        if n % 2:
            foreign.add_cut(pair, cut, n)
            placed.append((pair, cut))
    assert {(2.5, True), (2.5, False), (9.0, False)} <= seen  # near cuts and clear ones both met


def test_stub_clearance_batches_answer_as_measuring_to_everything():
    """`StubClearance.clear`, `clear_all` and `first_clear` gather what lies near a batch of
    candidates once and measure exact distances only where the bounding boxes come within
    the clearance: the same answers as measuring every candidate to every obstacle, pin,
    stub and via metal of another net (the rule as written before the batches)."""
    import random

    import shapely
    from shapely.geometry import LineString, Point, box

    from era_route.pins import StubClearance, centrelines
    rng = random.Random(11)

    cells = [(i * 1.6, j * 1.6) for i in range(12) for j in range(12)]  # one pin each: pins apart
    rng.shuffle(cells)

    def rect(k):
        x, y = cells[k][0] + rng.uniform(0, 0.5), cells[k][1] + rng.uniform(0, 0.5)
        return [round(x, 3), round(y, 3), round(x + rng.uniform(0.05, 1.0), 3), round(y + rng.uniform(0.05, 1.0), 3)]

    nets = [{"name": f"n{n}", "pins": [{"rect": rect(3 * n), "layer": "M1"}, {"rect": rect(3 * n + 1), "layer": "M2"},
                                        {"at": rect(3 * n + 2)[:2], "layer": "M1"}]} for n in range(40)]
    d = er.load_design({
        "name": "batches", "die": [0, 0, 20, 20], "grid": {"pitch": 0.5},
        "rules": {"wire_width": 0.1, "spacing": 0.12},
        "layers": [{"name": "M1", "gds": [10, 0]}, {"name": "M2", "gds": [20, 0]}],
        "vias": [{"name": "V1", "gds": [15, 0], "size": 0.1}],
        "obstacles": [{"polygon": [[1, 1], [1.6, 1], [1.6, 1.3], [1.3, 1.3], [1.3, 1.8], [1, 1.8]], "layer": "M1"},
                      {"rect": [10, 10, 10.4, 10.3], "layer": "M2"}],
        "nets": nets,
    })
    foreign = StubClearance(d)
    added: list[tuple[int, object, int, bool]] = []  # (layer, geometry, net, copper)

    def reference(layer, geom, net, metal):
        h = foreign.half[layer]
        less = h if metal else 0.0
        if any(o != net and shapely.distance(geom, g) < c - less - foreign.TOL
               for g, c, o in zip(foreign.geoms[layer], foreign.clr[layer], foreign.owner[layer])):
            return False
        return all(o == net or shapely.distance(geom, g) >= foreign.w_s[layer] - h * (metal + poly) - foreign.TOL
                   for lay, g, o, poly in added if lay == layer)

    def candidate():
        x, y = rng.uniform(0, 20), rng.uniform(0, 20)
        nx, ny = x + rng.choice([-1, 1]) * rng.uniform(0, 1.5), y + rng.choice([-1, 1]) * rng.uniform(0, 1.5)
        return rng.choice([((x, y),), ((x, y), (nx, y)), ((x, y), (nx, y), (nx, ny)), ((x, y), (x, ny), (nx, ny))])

    seen = set()
    for step in range(300):
        layer, net = rng.randrange(2), rng.randrange(40)
        pieces = [candidate() for _ in range(rng.randrange(1, 9))]
        want = [reference(layer, LineString(p) if len(p) > 1 else Point(*p[0]), net, False) for p in pieces]
        assert foreign.clear_all(layer, centrelines(pieces), net).tolist() == want
        assert foreign.first_clear(layer, pieces, net) == (want.index(True) if True in want else None)
        x, y = rng.uniform(0, 20), rng.uniform(0, 20)
        metal = box(x - 0.06, y - 0.06, x + 0.06, y + 0.06)
        assert foreign.clear(layer, metal, net, metal=True) == reference(layer, metal, net, True)
        seen.update(want)
        if step % 3 == 0:  # a stub or via metal chosen for the net
            lines = [p for p in pieces if len(p) > 1]
            poly = rng.random() < 0.3 or not lines
            geom = metal if poly else LineString(lines[0])
            foreign.add_stub(layer, geom, net, metal=poly)
            added.append((layer, geom, net, poly))
    assert seen == {True, False} and {poly for *_, poly in added} == {True, False}  # both met
