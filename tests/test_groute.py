"""The global route (era_route.groute, era_route.gkernels) and its guides (era_route.guides).

Capacities are compared with a loop-by-loop count, the weighted search with a slow
Dijkstra over the same costs read through 3-D views, and every route is checked for
connectivity by a walk over its decoded edges. Some tests also run with NUMBA_DISABLE_JIT=1
(`-m nojit`).
"""

from __future__ import annotations

import heapq
import itertools
from pathlib import Path

import numpy as np
import pytest

import era_route as er
from era_route import gkernels as gk
from era_route import groute as G
from era_route.errors import DesignError
from era_route.grid import GridGeometry
from era_route.guides import (guide_boxes, guides_text, read_guides, route_guides, write_guides)
from era_route.raster import rasterise
from era_route.tech import LayerTech, Tech, ViaTech

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT.parent / "shared" / "designs-real"
ISPD = REAL / "ispd18_test1"

nojit = pytest.mark.nojit


# ------------------------------------------------------------------ helpers and references


def fake_tech(tracks: list[int], directions: list[str], pitch: float = 1.0) -> Tech:
    """A Tech whose layer l has a wire pitch of tracks[l] nodes and the given directions."""
    layers = tuple(LayerTech(i, f"M{i + 1}", (10 * (i + 1), 0), 0.5 * t * pitch, 0.5 * t * pitch - 1e-6,
                             d, None, None) for i, (t, d) in enumerate(zip(tracks, directions)))
    sq = (-0.1, -0.1, 0.1, 0.1)
    vias = tuple(ViaTech(j, f"V{j}", (0, 0), sq, sq, sq, 0.0, None) for j in range(len(tracks) - 1))
    return Tech(layers, vias, 1.0)


def random_grid(rng, L, R, C, density=0.3):
    blocked = rng.random((L, R, C)) < density
    forbidden = np.zeros((L, R, C), np.uint16)
    bits = rng.integers(0, 10, size=(L, R, C))
    has = rng.random((L, R, C)) < 0.2
    forbidden[has] = (np.uint16(1) << bits[has].astype(np.uint16))
    return blocked, forbidden


def ref_capacity(blocked, forbidden, rs, cs, tracks, ew_ok, ns_ok, vias=False):
    """Loop-by-loop: on every boundary and layer, the most free crossings on one lattice."""
    L = blocked.shape[0]
    GR, GC = len(rs) - 1, len(cs) - 1

    def free(l, r, c):
        return not blocked[l, r, c]

    def ok(l, r, c, k):
        return not (int(forbidden[l, r, c]) >> k) & 1

    ew = np.zeros((L, GR, GC - 1), np.int64)
    ns = np.zeros((L, GR - 1, GC), np.int64)
    for l in range(L):
        t = tracks[l]
        for i in range(GR):
            for j in range(GC - 1):
                c = cs[j + 1]
                counts = [sum(1 for r in range(rs[i], rs[i + 1]) if r % t == p and free(l, r, c - 1)
                              and free(l, r, c) and ok(l, r, c - 1, 0) and ok(l, r, c, 4)) for p in range(t)]
                ew[l, i, j] = max(counts) if ew_ok[l] else 0
        for i in range(GR - 1):
            for j in range(GC):
                r = rs[i + 1]
                counts = [sum(1 for c in range(cs[j], cs[j + 1]) if c % t == p and free(l, r - 1, c)
                              and free(l, r, c) and ok(l, r - 1, c, 2) and ok(l, r, c, 6)) for p in range(t)]
                ns[l, i, j] = max(counts) if ns_ok[l] else 0
    via = None
    if vias:
        via = np.zeros((L - 1, GR, GC), np.int64)
        for l in range(L - 1):
            t = max(tracks[l], tracks[l + 1])
            for i in range(GR):
                for j in range(GC):
                    best = 0
                    for pr, pc in itertools.product(range(t), range(t)):
                        n = sum(1 for r in range(rs[i], rs[i + 1]) for c in range(cs[j], cs[j + 1])
                                if r % t == pr and c % t == pc and free(l, r, c) and free(l + 1, r, c)
                                and ok(l, r, c, 8) and ok(l + 1, r, c, 9))
                        best = max(best, n)
                    via[l, i, j] = best
    return ew, ns, via


def edge_list(shape):
    """Every edge of the GCell graph as (a, b, edge index), from the 3-D views' layout."""
    L, R, C = shape
    idx = np.arange(L * R * (C - 1) + L * (R - 1) * C + (L - 1) * R * C)
    ov, ou = L * R * (C - 1), L * R * (C - 1) + L * (R - 1) * C
    h, v, u = idx[:ov].reshape(L, R, C - 1), idx[ov:ou].reshape(L, R - 1, C), idx[ou:].reshape(L - 1, R, C)
    node = np.arange(L * R * C).reshape(L, R, C)
    out = []
    for l, i, j in np.ndindex(h.shape):
        out.append((node[l, i, j], node[l, i, j + 1], h[l, i, j]))
    for l, i, j in np.ndindex(v.shape):
        out.append((node[l, i, j], node[l, i + 1, j], v[l, i, j]))
    for l, i, j in np.ndindex(u.shape):
        out.append((node[l, i, j], node[l + 1, i, j], u[l, i, j]))
    return out


def slow_dijkstra(cost, shape, sources, targets):
    """Least cost from any source to any target (None if unreachable): heapq, adjacency lists."""
    adj: dict[int, list[tuple[int, int]]] = {}
    for a, b, e in edge_list(shape):
        if cost[e] >= 0:
            adj.setdefault(int(a), []).append((int(b), int(cost[e])))
            adj.setdefault(int(b), []).append((int(a), int(cost[e])))
    dist = {int(s): 0 for s in sources}
    heap = [(0, int(s)) for s in sources]
    heapq.heapify(heap)
    tset = {int(t) for t in targets}
    while heap:
        d, n = heapq.heappop(heap)
        if d > dist[n]:
            continue
        if n in tset:
            return d
        for m, w in adj.get(n, ()):
            if d + w < dist.get(m, 1 << 62):
                dist[m] = d + w
                heapq.heappush(heap, (d + w, m))
    return None


def run_search(cost, shape, sources, targets, window=None):
    L, R, C = shape
    n = L * R * C
    sources = np.asarray(sources, np.int64)
    targets = np.asarray(targets, np.int64)
    tl, ti, tj = targets // (R * C), (targets // C) % R, targets % C
    box = np.array([tl.min(), tl.max(), ti.min(), ti.max(), tj.min(), tj.max()], np.int64)
    win = np.array([0, R, 0, C] if window is None else window, np.int64)
    g, pred = np.zeros(n, np.int64), np.zeros(n, np.int64)
    mark, tmark = np.zeros(n, np.int32), np.zeros(n, np.int32)
    hk, hn = np.zeros(7 * n + len(sources), np.int64), np.zeros(7 * n + len(sources), np.int64)
    ou = L * R * (C - 1) + L * (R - 1) * C
    planar, via = cost[:ou], cost[ou:]
    hp = int(planar[planar >= 0].min(initial=0))  # the cheapest edge of each kind: admissible
    hv = int(via[via >= 0].min(initial=0))
    found, _ = gk.search(cost, L, R, C, sources, targets, box, win, np.int64(hp), np.int64(hv),
                         g, pred, mark, tmark, np.int32(1), hk, hn)
    if found < 0:
        return None, None
    out = np.zeros(n, np.int64)
    k = gk.trace(pred, np.int64(found), out)
    return int(g[found]), out[:k][::-1].copy()


def decode(edges, shape):
    """Node pairs of edge indices, through the reference edge list."""
    table = {int(e): (int(a), int(b)) for a, b, e in edge_list(shape)}
    return [table[int(e)] for e in edges]


def check_tree(route: G.GlobalRoute, i: int):
    """Net i's edges form one connected tree that holds every pin (some node of each) and
    exactly the tree's nodes."""
    shape = route.gcells.shape
    pairs = decode(route.edges[i], shape)
    pins = [p for p in route.pins[i] if len(p)]
    nodes = set(route.nodes[i].tolist())
    touched = {n for ab in pairs for n in ab}
    assert touched <= nodes
    for p in pins:
        assert set(p.tolist()) <= nodes  # a pin's GCells are all on the tree
    adj: dict[int, set[int]] = {n: set() for n in nodes}
    for a, b in pairs:
        adj[a].add(b)
        adj[b].add(a)
    # a pin's own GCells are joined by the pin itself
    for p in pins:
        for a, b in zip(p[:-1].tolist(), p[1:].tolist()):
            adj[a].add(b)
            adj[b].add(a)
    start = int(pins[0][0]) if pins else None
    seen = {start} if pins else set()
    stack = list(seen)
    while stack:
        n = stack.pop()
        for m in adj[n]:
            if m not in seen:
                seen.add(m)
                stack.append(m)
    assert seen == nodes, "the net's GCells are not connected"
    assert len(pairs) == len(set(route.edges[i].tolist()))


def unit_gcells(L, R, C) -> G.GCellGrid:
    """GCells of one node each."""
    grid = GridGeometry(L, R, C, 1.0, (0.5, 0.5))
    return G.gcells_from_lines(grid, np.arange(C + 1.0), np.arange(R + 1.0))


def uniform_capacity(L, R, C, cap=1, via_cap=G.UNLIMITED) -> G.Capacity:
    g = unit_gcells(L, R, C)
    ne = L * R * (C - 1) + L * (R - 1) * C
    caps = np.concatenate([np.full(ne, cap, np.int64), np.full((L - 1) * R * C, via_cap, np.int64)])
    return G.Capacity(g, caps, np.ones(len(caps), bool), (1,) * L)


# ------------------------------------------------------------------ GCell grids


@nojit
def test_gcells_from_lines_assigns_nodes_by_centre():
    grid = GridGeometry(1, 4, 10, 1.0, (0.5, 0.5))  # node x = 0.5 .. 9.5
    g = G.gcells_from_lines(grid, [0, 3, 7, 10], [0, 4])
    assert g.col_start.tolist() == [0, 3, 7, 10]
    assert g.col_of.tolist() == [0, 0, 0, 1, 1, 1, 1, 2, 2, 2]
    assert g.shape == (1, 1, 3)
    with pytest.raises(ValueError, match="x_lines: GCell 1"):
        G.gcells_from_lines(grid, [0, 3, 3.2, 10], [0, 4])
    with pytest.raises(ValueError, match="y_lines"):
        G.gcells_from_lines(grid, [0, 10], [4, 0])


def test_uniform_gcells_default_size_is_tracks_of_wire_pitch():
    design = er.load_design(ROOT / "designs" / "board2.json")
    grid = GridGeometry.of(design)
    g = G.uniform_gcells(design, grid)
    sizes = np.diff(g.col_start)
    assert (sizes[:-1] == G.DEFAULT_TRACKS).all() and 0 < sizes[-1] <= G.DEFAULT_TRACKS
    assert g.x_lines[0] == design.die[0] and g.x_lines[-1] == design.die[2]
    with pytest.raises(ValueError, match="size"):
        G.uniform_gcells(design, grid, 0)


# ------------------------------------------------------------------ capacities


@nojit
@pytest.mark.parametrize("seed", range(6))
def test_capacities_match_a_brute_force_count(seed):
    rng = np.random.default_rng(seed)
    L, R, C = 3, int(rng.integers(9, 16)), int(rng.integers(9, 16))
    blocked, forbidden = random_grid(rng, L, R, C)
    tracks = [1, 2, 3]
    dirs = [["all", "horizontal", "vertical"], ["manhattan", "all", "all"]][seed % 2]
    tech = fake_tech(tracks, dirs)
    grid = GridGeometry(L, R, C, 1.0, (0.5, 0.5))
    xs = np.unique(np.concatenate([[0, C], rng.integers(1, C, size=3)])).astype(float)
    ys = np.unique(np.concatenate([[0, R], rng.integers(1, R, size=3)])).astype(float)
    gc = G.gcells_from_lines(grid, xs, ys)
    cap = G.capacities(gc, blocked, forbidden, tech, via_capacity=True)
    assert cap.tracks == tuple(tracks)
    ew_ok = [d != "vertical" for d in dirs]
    ns_ok = [d != "horizontal" for d in dirs]
    ew, ns, via = ref_capacity(blocked, forbidden, gc.row_start, gc.col_start, tracks, ew_ok, ns_ok, vias=True)
    h, v, u = cap.views()
    assert (h == ew).all() and (v == ns).all() and (u == via).all()
    hu, vu, uu = cap.views(cap.usable)
    assert (hu == np.array(ew_ok)[:, None, None]).all() and (vu == np.array(ns_ok)[:, None, None]).all()
    assert uu.all()
    unlimited = G.capacities(gc, blocked, forbidden, tech)
    assert (unlimited.views()[2] == G.UNLIMITED).all()


def test_capacities_preferred_directions_and_open_grid():
    tech = fake_tech([2, 2], ["all", "all"])
    tech = Tech(tuple(ly.__class__(**{**ly.__dict__, "direction": d})
                      for ly, d in zip(tech.layers, ("horizontal", "vertical"))), tech.vias, 1.0)
    grid = GridGeometry(2, 20, 20, 1.0, (0.5, 0.5))
    gc = G.gcells_from_lines(grid, [0, 10, 20], [0, 10, 20])
    blocked = np.zeros(grid.shape, bool)
    both = G.capacities(gc, blocked, None, tech)
    h, v, _ = both.views()
    assert (h == 5).all() and (v == 5).all()  # 10 nodes a side, a track every 2
    pref = G.capacities(gc, blocked, None, tech, directions="preferred")
    h, v, _ = pref.views()
    hu, vu, _ = pref.views(pref.usable)
    assert (h[0] == 5).all() and (v[0] == 0).all() and not vu[0].any() and hu[0].all()
    assert (h[1] == 0).all() and (v[1] == 5).all() and not hu[1].any()
    with pytest.raises(ValueError, match="directions"):
        G.capacities(gc, blocked, None, tech, directions="diagonal")


# ------------------------------------------------------------------ the weighted search


@nojit
@pytest.mark.parametrize("seed", range(12))
def test_search_matches_slow_dijkstra(seed):
    rng = np.random.default_rng(100 + seed)
    L, R, C = int(rng.integers(1, 4)), int(rng.integers(2, 8)), int(rng.integers(2, 8))
    shape = (L, R, C)
    ne = L * R * (C - 1) + L * (R - 1) * C + (L - 1) * R * C
    cost = rng.integers(1, 20, size=ne).astype(np.int64)
    cost[rng.random(ne) < 0.25] = -1
    n = L * R * C
    sources = rng.choice(n, size=int(rng.integers(1, 4)), replace=False)
    rest = np.setdiff1d(np.arange(n), sources)
    targets = rng.choice(rest, size=min(len(rest), int(rng.integers(1, 4))), replace=False)
    want = slow_dijkstra(cost, shape, sources, targets)
    got, path = run_search(cost, shape, sources, targets)
    assert got == want
    if got is not None:
        assert path[0] in sources and path[-1] in targets
        e = np.zeros(len(path) - 1, np.int64)
        gk.path_edges(path, L, R, C, e)
        pairs = decode(e, shape)
        assert all({a, b} == {int(x), int(y)} for (a, b), x, y in zip(pairs, path[:-1], path[1:]))
        assert int(cost[e].sum()) == got and (cost[e] >= 0).all()


@nojit
def test_search_window_keeps_the_path_inside():
    L, R, C = 1, 7, 7
    cap = uniform_capacity(L, R, C)
    cost = np.full(len(cap.cap), 10, np.int64)
    h, v, _ = cap.views(cost)
    h[0, 3, :] = 1  # a cheap row outside the window below
    src, dst = [0 * R * C + 1 * C + 0], [0 * R * C + 1 * C + 6]
    full, _ = run_search(cost, (L, R, C), src, dst)
    inside, path = run_search(cost, (L, R, C), src, dst, window=(0, 3, 0, C))
    assert full < inside == 60
    assert all((p // C) % R < 3 for p in path)
    none, _ = run_search(cost, (L, R, C), src, dst, window=(0, R, 0, 6))  # the goal's column left out
    assert none is None


# ------------------------------------------------------------------ negotiation


@nojit
def test_negotiation_removes_overflow_where_greedy_overflows():
    cap = uniform_capacity(1, 5, 7, cap=1)
    pin = lambda i, j: np.array([[0, i, j]])  # noqa: E731
    nets = [[pin(2, 0), pin(2, 6)] for _ in range(3)]
    greedy = G.global_route(cap, nets, gcell_coords=True, max_iterations=0, present=0.0)
    assert greedy.stats.overflow > 0 and greedy.stats.iterations == 0
    neg = G.global_route(cap, nets, gcell_coords=True, max_iterations=20, present=0.0)
    assert neg.stats.overflow == 0 and neg.stats.iterations >= 1
    assert neg.stats.history[0] == greedy.stats.overflow and neg.stats.history[-1] == 0
    assert (neg.usage <= cap.cap).all()
    for i in range(3):
        check_tree(neg, i)
    assert neg.stats.wirelength > greedy.stats.wirelength  # the detours


def test_negotiation_on_random_congested_nets_is_connected_and_deterministic():
    rng = np.random.default_rng(7)
    L, R, C = 3, 12, 12
    cap = uniform_capacity(L, R, C, cap=2)
    nets = []
    for _ in range(60):
        k = int(rng.integers(2, 6))
        nets.append([np.array([[int(rng.integers(0, L)), int(rng.integers(3, 9)), int(rng.integers(0, C))]])
                     for _ in range(k)])
    a = G.global_route(cap, nets, gcell_coords=True)
    b = G.global_route(cap, nets, gcell_coords=True)
    greedy = G.global_route(cap, nets, gcell_coords=True, max_iterations=0, present=0.0)
    assert a.stats.overflow < greedy.stats.overflow
    assert not a.failed
    for i in range(len(nets)):
        check_tree(a, i)
        assert (a.nodes[i] == b.nodes[i]).all() and (a.edges[i] == b.edges[i]).all()
    assert (a.usage == b.usage).all() and a.stats.history == b.stats.history
    np.testing.assert_array_equal(a.usage, np.bincount(np.concatenate(a.edges), minlength=len(cap.cap)))


@nojit
def test_unreachable_pin_is_reported_not_raised():
    cap = uniform_capacity(1, 3, 3)
    usable = cap.usable.copy()
    h, v, _ = cap.views(usable)
    h[0, :, 1] = False  # nothing crosses from column 1 to column 2
    cut = G.Capacity(cap.gcells, cap.cap, usable, cap.tracks)
    r = G.global_route(cut, [[np.array([[0, 0, 0]]), np.array([[0, 0, 2]])], [np.array([[0, 1, 0]])]],
                       gcell_coords=True)
    assert r.failed == [0]
    with pytest.raises(ValueError, match=r"nets\[0\]\[1\]"):
        G.global_route(cut, [[np.array([[0, 0, 0]]), np.array([[0, 5, 0]])]], gcell_coords=True)
    with pytest.raises(ValueError, match="via_cost"):
        G.global_route(cut, [], via_cost=-1)
    with pytest.raises(ValueError, match="window"):
        G.global_route(cut, [], window=-2)


# ------------------------------------------------------------------ on a design


@pytest.fixture(scope="module")
def board2():
    design = er.load_design(ROOT / "designs" / "board2.json")
    grid = GridGeometry.of(design)
    raster = rasterise(design, grid)
    gc = G.uniform_gcells(design, grid, 20)
    route = G.route_design(design, raster.blocked, raster.forbidden, grid=grid, gcells=gc)
    return design, grid, raster, route


def test_design_route_covers_pins_and_is_connected(board2):
    design, grid, raster, route = board2
    assert route.names == [n.name for n in design.nets] and not route.failed
    pins = G.pin_nodes(design, grid)
    for i in range(len(design.nets)):
        check_tree(route, i)
        want = {int(v) for p in pins[i] for v in route.gcells.flat(p)}
        assert want <= set(route.nodes[i].tolist())
    s = route.stats
    assert s.wirelength == sum(int(np.count_nonzero(e < route.capacity.offsets[2])) for e in route.edges)
    assert s.overflow == int(route.overflow().sum())


def test_corridor_boxes_cover_the_pins(board2):
    design, grid, raster, route = board2
    pins = G.pin_nodes(design, grid)
    for i in range(len(design.nets)):
        mask = route.corridor_mask(i, margin=2)
        for p in pins[i]:
            assert mask[p[:, 0], p[:, 1], p[:, 2]].all()
        tight = route.corridor_mask(i)
        assert tight.sum() < mask.sum()
        # the mask is exactly the union of the net's GCells
        g = route.gcells
        want = np.zeros(grid.shape, bool)
        for lay, gi, gj in route.cells(i):
            want[lay, g.row_start[gi]:g.row_start[gi + 1], g.col_start[gj]:g.col_start[gj + 1]] = True
        assert (tight == want).all()
    order = route.order_hint()
    assert sorted(order) == list(range(len(design.nets)))
    lengths = [len(route.edges[i]) for i in order]
    assert lengths == sorted(lengths)
    assert sorted(route.order_hint("congestion")) == list(range(len(design.nets)))
    with pytest.raises(ValueError, match="by"):
        route.order_hint("size")


def test_merge_cells_covers_exactly():
    rng = np.random.default_rng(3)
    cells = np.unique(np.stack([rng.integers(0, 2, 80), rng.integers(0, 6, 80), rng.integers(0, 6, 80)], 1), axis=0)
    rects = G.merge_cells(cells)
    covered = [(l, i, j) for l, i0, j0, i1, j1 in rects for i in range(i0, i1 + 1) for j in range(j0, j1 + 1)]
    assert sorted(covered) == sorted(map(tuple, cells.tolist()))  # every cell once


# ------------------------------------------------------------------ guides


def test_guides_round_trip_and_are_deterministic(board2, tmp_path):
    design, grid, raster, route = board2
    guides = route_guides(route, design)
    assert set(guides) == {n.name for n in design.nets}
    p = write_guides(tmp_path / "a.guide", design, guides)
    back = read_guides(p, design)
    assert back == guides
    q = write_guides(tmp_path / "b.guide", design, read_guides(p, design))
    assert p.read_bytes() == q.read_bytes()
    again = G.route_design(design, raster.blocked, raster.forbidden, grid=grid, gcells=route.gcells)
    assert guides_text(design, route_guides(again, design)) == p.read_text()
    # guides back onto the grid: the same nodes as the route's own corridor
    for i, net in enumerate(design.nets[:5]):
        boxes = guide_boxes(design, grid, back[net.name])
        mask = np.zeros(grid.shape, bool)
        for lay, r0, c0, r1, c1 in boxes:
            mask[lay, r0:r1, c0:c1] = True
        assert (mask >= route.corridor_mask(i)).all()
    assert not list(tmp_path.glob(".*tmp*"))


def _guide(tmp_path, text):
    p = tmp_path / "g.guide"
    p.write_text(text)
    return p


@pytest.mark.parametrize("text, where, words", [
    ("n1\n(\n0 0 10 10 M1\n", "g.guide:3", "no closing"),
    ("n1\n0 0 10 10 M1\n)\n", "g.guide:2", "expected '('"),
    ("n1\n(\n0 0 10 M1\n)\n", "g.guide:3", "x1 y1 x2 y2"),
    ("n1\n(\n0 0 1.5 10 M1\n)\n", "g.guide:3", "integers"),
    ("n1\n(\n10 0 0 10 M1\n)\n", "g.guide:3", "inverted"),
    ("n1\n(\n0 0 10 10 M7\n)\n", "g.guide:3", "unknown layer 'M7'"),
    ("nope\n(\n)\n", "g.guide:1", "unknown net 'nope'"),
    ("n1\n(\n)\n\nn1\n(\n)\n", "g.guide:5", "given twice (first at line 1)"),
    ("n1 n2\n(\n)\n", "g.guide:1", "net name"),
    ("n1\n", "g.guide:1", "expected '('"),
])
def test_read_guides_bad_input_names_the_line(tmp_path, text, where, words):
    design = er.load_design({"name": "t", "units": "um", "die": [0, 0, 20, 20], "grid": {"pitch": 1.0},
                             "rules": {"wire_width": 0.4, "spacing": 0.4, "via_cost": 1.0},
                             "layers": [{"name": "M1", "gds": [1, 0]}],
                             "nets": [{"name": "n1", "pins": [{"at": [1.5, 1.5]}, {"at": [9.5, 9.5]}]}]})
    with pytest.raises(DesignError) as exc:
        read_guides(_guide(tmp_path, text), design)
    msg = str(exc.value)
    assert msg.startswith(where + ":") and words in msg and "\n" not in msg
    with pytest.raises(DesignError, match="not found"):
        read_guides(tmp_path / "missing.guide", design)


def test_read_guides_matches_escaped_names(tmp_path):
    design = er.load_design({"name": "t", "units": "um", "die": [0, 0, 20, 20], "grid": {"pitch": 1.0},
                             "rules": {"wire_width": 0.4, "spacing": 0.4, "via_cost": 1.0},
                             "layers": [{"name": "M1", "gds": [1, 0]}],
                             "nets": [{"name": "a[1]", "pins": [{"at": [1.5, 1.5]}, {"at": [9.5, 9.5]}]},
                                      {"name": "b(c)", "pins": [{"at": [3.5, 1.5]}, {"at": [5.5, 9.5]}]}]})
    got = read_guides(_guide(tmp_path, "a\\[1\\]\n(\n0 0 1000 1000 M1\n)\nb_c_\n(\n)\n"), design)
    assert got == {"a[1]": [(0, 0, 0, 1000, 1000)], "b(c)": []}
    assert "b_c_\n(\n)\n" in guides_text(design, got)
    with pytest.raises(ValueError, match="unknown net"):
        guides_text(design, {"zz": []})


@pytest.mark.skipif(not ISPD.is_dir(), reason="../shared/designs-real is absent")
def test_reads_the_shared_ispd18_guide(tmp_path):
    design = er.load_def(ISPD / "ispd18_test1.input.def", [ISPD / "ispd18_test1.input.lef"])
    guides = read_guides(ISPD / "ispd18_test1.input.guide", design)
    assert len(guides) == len(design.nets) == 3152  # net3153 (one pin) is not routed: skipped
    assert sum(len(r) for r in guides.values()) == 49110
    assert guides["net2678"][0] == (0, 162000, 68400, 174000, 74100)
    grid = GridGeometry.of(design)
    gc = G.guide_gcells(design, grid, guides, 2000)
    assert np.allclose(np.diff(gc.x_lines)[:-1], 3.0) and np.allclose(np.diff(gc.y_lines)[:-1], 2.85)
    p = write_guides(tmp_path / "ispd.guide", design, guides)
    assert read_guides(p, design) == {k: sorted(set(v)) for k, v in guides.items()}
    assert G.def_gcells(design, grid) is None  # this DEF has no GCELLGRID
    boxes = guide_boxes(design, grid, guides["net2678"], margin=1)
    assert boxes and all(0 <= lay < 9 and r0 < r1 and c0 < c1 for lay, r0, c0, r1, c1 in boxes)


def test_gcell_grid_from_guides_and_from_def_gcellgrid(board2):
    from types import SimpleNamespace

    design, grid, raster, route = board2
    gc = G.guide_gcells(design, grid, route_guides(route, design), 1000)
    assert np.allclose(gc.x_lines, route.gcells.x_lines) and np.allclose(gc.y_lines, route.gcells.y_lines)
    assert G.def_gcells(design, grid) is None  # a JSON design has no DEF
    text = "GCELLGRID X 0 DO 16 STEP 20000 ;\nGCELLGRID Y 0 DO 3 STEP 50000 ;\nGCELLGRID Y 150000 DO 2 STEP 25000 ;\n"
    fake = SimpleNamespace(imported=SimpleNamespace(text=text, units=1000), die=design.die)
    g = G.def_gcells(fake, grid)
    assert np.allclose(g.x_lines, np.arange(0, 301, 20)) and np.allclose(g.y_lines, [0, 50, 100, 150, 175, 200])
    # a GCELLGRID whose first and last cells are slivers holding no node (gcd_sky130's starts
    # 0.065 um in, under its 0.24 um pitch): they are merged into their neighbours
    pitch = grid.pitch
    text = (f"GCELLGRID X 0 DO 2 STEP {round(pitch * 300)} ;\nGCELLGRID X {round(pitch * 300)} DO 10 STEP 20000 ;\n"
            f"GCELLGRID Y 0 DO 3 STEP 50000 ;\nGCELLGRID Y {200000 - round(pitch * 300)} DO 1 STEP 1 ;\n")
    g = G.def_gcells(SimpleNamespace(imported=SimpleNamespace(text=text, units=1000), die=design.die), grid)
    assert all(np.diff(g.col_start) > 0) and all(np.diff(g.row_start) > 0)  # every GCell holds nodes
    assert g.x_lines[0] == 0 and g.x_lines[-1] == design.die[2] and g.y_lines[-1] == design.die[3]
    assert not np.any(np.isclose(g.x_lines, pitch * 0.3)) and not np.any(np.isclose(g.y_lines, 200 - pitch * 0.3))
    # uniform GCells on a grid whose nodes start more than half a pitch inside the die (gcd_sky130:
    # rows from 0.185 um at a 0.24 um pitch): no sliver below the first node
    from era_route.grid import GridGeometry

    shifted = GridGeometry(grid.layers, grid.rows - 1, grid.cols - 1, pitch,
                           (grid.origin[0] + 0.7 * pitch, grid.origin[1] + 0.7 * pitch))
    u = G.uniform_gcells(design, shifted, size=5)
    assert all(np.diff(u.col_start) > 0) and all(np.diff(u.row_start) > 0)
    assert u.x_lines[0] == design.die[0] and u.y_lines[0] == design.die[1]
    with pytest.raises(ValueError, match="guides"):
        G.guide_gcells(design, grid, {"x": [(0, 0, 0, 300000, 200000)]}, 1000)
