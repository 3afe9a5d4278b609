"""The path clean-up (era_route.cleanup) against the independent validator and Dijkstra.

Every cleaned path goes through tests/validate.py (`validate_path` recomputes length / vias
/ cost from the cells alone); the reference optimum comes from tests/reference.py.
"""

from __future__ import annotations

from pathlib import Path as FsPath

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from era_route import kernels as K
from era_route.cleanup import cleanup_cells
from era_route.errors import SearchError
from era_route.search import Searcher, find_path
from reference import dijkstra
from validate import ROOT2, check_result, validate_path

TOL = 1e-9
FAST = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow])

# a grid on which ERA* returns a path 0.83 longer than the optimum (found by a seeded
# sweep; test_era_detour_recovered checks that it still does)
ERA_DETOUR = """
...#...###.#
..........#.
...##.#.#...
##......#.#.
.##.#.##.#..
....#.#.....
............
.......##...
"""


def grid(text: str) -> np.ndarray:
    return np.array([[ch == "#" for ch in line] for line in text.strip().splitlines()], dtype=bool)


def bends(cells: np.ndarray) -> int:
    d = np.diff(np.asarray(cells), axis=0)
    return int(np.count_nonzero(np.any(d[1:] != d[:-1], axis=1))) if len(d) > 1 else 0


def via_steps(cells: np.ndarray) -> list:
    """The layer changes of a 3-D path, as (from cell, to cell)."""
    c = np.asarray(cells)
    if c.shape[1] != 3:
        return []
    return [(tuple(c[i]), tuple(c[i + 1])) for i in range(len(c) - 1) if c[i, 0] != c[i + 1, 0]]


def check_cleaned(cleaned, original, blocked, *, corner_cutting=False, forbidden=None, via_cost=1.0):
    """validate_path on the cleaned path: same end nodes, legal, never costlier; returns
    (cleaned check, original check)."""
    orig = validate_path(blocked, original, original[0], original[-1], corner_cutting=corner_cutting,
                         forbidden=forbidden, via_cost=via_cost, simple=False)
    chk = validate_path(blocked, cleaned, original[0], original[-1], corner_cutting=corner_cutting,
                        forbidden=forbidden, via_cost=via_cost)
    assert cleaned.dtype == np.int64 and cleaned.shape[1] == np.asarray(original).shape[1]
    assert chk.cost <= orig.cost + TOL, (chk.cost, orig.cost)
    if abs(chk.cost - orig.cost) < TOL:  # nothing shortened: only bends may have gone
        assert bends(cleaned) <= bends(original), (bends(cleaned), bends(original))
    return chk, orig


# --------------------------------------------------------------------------------------
# random grids, against the reference Dijkstra
# --------------------------------------------------------------------------------------
@st.composite
def problems(draw):
    is3d = draw(st.booleans())
    if is3d:
        shape = (draw(st.integers(2, 3)), draw(st.integers(1, 12)), draw(st.integers(1, 12)))
    else:
        shape = (draw(st.integers(1, 22)), draw(st.integers(1, 22)))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    blocked = rng.random(shape) < draw(st.sampled_from([0.0, 0.1, 0.2, 0.3, 0.4]))
    start = tuple(int(rng.integers(0, n)) for n in shape)
    goal = tuple(int(rng.integers(0, n)) for n in shape)
    blocked[start] = blocked[goal] = False
    fb = None
    if draw(st.booleans()):
        bits = rng.random(shape + (10,)) < draw(st.sampled_from([0.05, 0.15, 0.3]))
        fb = (bits * (1 << np.arange(10))).sum(axis=-1).astype(np.uint16)
    return blocked, start, goal, draw(st.booleans()), fb, draw(st.sampled_from([0.0, 1.0, 2.5]))


OPTIONS = st.fixed_dictionaries(dict(passes=st.integers(0, 3), window=st.sampled_from([0, 0, 2, 5]),
                                     radius=st.sampled_from([0, 0, 1, 2])))


@settings(max_examples=300, **FAST)
@given(problems(), st.sampled_from(["era", "ra", "astar"]), OPTIONS)
def test_random_grids_against_dijkstra(p, alg, opts):
    blocked, start, goal, cc, fb, via = p
    s = Searcher(blocked, corner_cutting=cc, forbidden_moves=fb, via_cost=via)
    res = s.find(start, goal, algorithm=alg)
    if not res.found:
        return
    grid_before = s.blocked.copy()
    cleaned = cleanup_cells(res.cells, s, **opts)
    assert np.array_equal(s.blocked, grid_before)  # the corridor fence is lifted again
    chk, orig = check_cleaned(cleaned, res.cells, blocked, corner_cutting=cc, forbidden=fb, via_cost=via)
    opt = dijkstra(blocked, start, goal, corner_cutting=cc, forbidden=fb, via_cost=via)
    assert chk.cost >= opt - TOL, (chk.cost, opt)
    if opts["radius"] == 0:  # straightening is planar: the vias stay where they were
        assert via_steps(cleaned) == via_steps(res.cells)
    if alg == "astar":
        assert abs(chk.cost - opt) < TOL
    # find(cleanup=True) returns the same path, with its metrics
    if opts == dict(passes=2, window=0, radius=0):
        r2 = s.find(start, goal, algorithm=alg, cleanup=True)
        check_result(r2, blocked, start, goal, corner_cutting=cc, forbidden=fb, via_cost=via)
        assert np.array_equal(r2.cells, cleaned)
        assert r2.expanded == res.expanded


@settings(max_examples=60, **FAST)
@given(st.integers(0, 2**32 - 1), st.booleans())
def test_several_starts_keep_the_start_found(seed, cc):
    rng = np.random.default_rng(seed)
    blocked = rng.random((2, 10, 12)) < 0.25
    starts = [(int(rng.integers(2)), int(rng.integers(10)), int(rng.integers(12))) for _ in range(3)]
    goal = (1, 9, 11)
    for c in starts + [goal]:
        blocked[c] = False
    res = find_path(blocked, starts, goal, corner_cutting=cc, cleanup=True)
    plain = find_path(blocked, starts, goal, corner_cutting=cc)
    if not plain.found:
        assert not res.found
        return
    chk = check_result(res, blocked, starts, goal, corner_cutting=cc)
    assert tuple(res.cells[0]) == tuple(plain.cells[0]) and chk.cost <= plain.cost + TOL
    assert chk.cost >= dijkstra(blocked, starts, goal, corner_cutting=cc) - TOL


# --------------------------------------------------------------------------------------
# designed cases
# --------------------------------------------------------------------------------------
def test_era_detour_recovered():
    """A known ERA* non-optimal path: the clean-up reaches the optimum."""
    g = grid(ERA_DETOUR)
    s = Searcher(g)
    start, goal = (0, 0), (7, 11)
    opt = dijkstra(g, start, goal)
    era = s.find(start, goal)
    echk = check_result(era, g, start, goal)
    assert echk.length > opt + 0.5  # the case still shows ERA*'s extra length
    cleaned = cleanup_cells(era.cells, s)
    chk, _ = check_cleaned(cleaned, era.cells, g)
    assert abs(chk.length - opt) < TOL
    res = s.find(start, goal, cleanup=True)
    check_result(res, g, start, goal)
    assert abs(res.length - opt) < TOL and np.array_equal(res.cells, cleaned)


def test_detour_on_open_grid_becomes_the_octile_line():
    g = np.zeros((6, 9), dtype=bool)
    # right along row 0, down, back left along row 3, down to row 5, right: many bends
    cells = [(0, c) for c in range(0, 8)] + [(r, 7) for r in range(1, 4)] + [(3, c) for c in range(6, 1, -1)] \
        + [(4, 2), (5, 3), (5, 4), (5, 5)]
    s = Searcher(g)
    cleaned = cleanup_cells(np.array(cells), s)
    chk, orig = check_cleaned(cleaned, np.array(cells), g)
    assert abs(chk.length - (5 * ROOT2)) < TOL  # (0,0) -> (5,5): the octile distance
    assert bends(cleaned) == 0 and orig.length > 19


@pytest.mark.parametrize("cc", [False, True])
def test_no_corner_cutting_in_shortcuts(cc):
    """The straight diagonal (0,0) -> (2,2) passes a blocked corner at (1,0): legal only with
    corner cutting."""
    g = np.zeros((3, 3), dtype=bool)
    g[1, 0] = True
    cells = np.array([(0, 0), (0, 1), (0, 2), (1, 2), (2, 2)])
    s = Searcher(g, corner_cutting=cc)
    cleaned = cleanup_cells(cells, s)
    chk, _ = check_cleaned(cleaned, cells, g, corner_cutting=cc)
    assert abs(chk.length - dijkstra(g, (0, 0), (2, 2), corner_cutting=cc)) < TOL
    assert abs(chk.length - (2 * ROOT2 if cc else 2 + ROOT2)) < TOL
    assert (cleaned[1].tolist() == [1, 1]) == cc


def test_forbidden_moves_respected():
    """The shortcut's diagonal out of (0,0) is forbidden: the clean-up must keep a legal,
    longer path; without the mask it takes the diagonal."""
    g = np.zeros((4, 4), dtype=bool)
    cells = np.array([(0, 0), (0, 1), (0, 2), (0, 3), (1, 3), (2, 3), (3, 3)])
    s = Searcher(g)
    free = cleanup_cells(cells, s)
    check_cleaned(free, cells, g)
    assert free.tolist() == [[0, 0], [1, 1], [2, 2], [3, 3]]
    fb = np.zeros((4, 4), dtype=np.uint16)
    fb[0, 0] = 1 << 1  # no (+1, +1) out of (0, 0)
    fb[1, 1] = 1 << 1
    s = Searcher(g, forbidden_moves=fb)
    cleaned = cleanup_cells(cells, s)
    chk, _ = check_cleaned(cleaned, cells, g, forbidden=fb)
    assert chk.length < 6 and [0, 0] == cleaned[0].tolist()
    assert cleaned[1].tolist() != [1, 1]


def test_three_d_vias_kept_and_corridor_search():
    g = np.zeros((2, 5, 9), dtype=bool)
    g[0, :, 4] = True  # a wall on layer 0: cross it on the bridge (2, 3..5) of layer 1
    g[1] = True
    g[1, 2, 3:6] = False
    cells = np.array([(0, 0, 0), (0, 0, 1), (0, 0, 2), (0, 1, 2), (0, 2, 2), (0, 2, 3), (1, 2, 3), (1, 2, 4),
                      (1, 2, 5), (0, 2, 5), (0, 3, 6), (0, 3, 7), (0, 2, 8)])
    for radius in (0, 1, 2):
        s = Searcher(g, via_cost=3.0)
        cleaned = cleanup_cells(cells, s, radius=radius)
        chk, orig = check_cleaned(cleaned, cells, g, via_cost=3.0)
        assert chk.vias == 2 and chk.cost >= dijkstra(g, (0, 0, 0), (0, 2, 8), via_cost=3.0) - TOL
        if radius == 0:
            assert via_steps(cleaned) == via_steps(cells)
        assert chk.cost < orig.cost


def test_grid_edits_respected():
    """The clean-up sees the searcher's current grid (as the router edits it)."""
    g = np.zeros((5, 5), dtype=bool)
    cells = np.array([(0, 0), (0, 1), (0, 2), (0, 3), (0, 4), (1, 4), (2, 4), (3, 4), (4, 4)])
    s = Searcher(g)
    s.blocked[0, 2, 2] = True  # a new obstacle on the diagonal
    cleaned = cleanup_cells(cells, s)
    now = s.blocked[0].copy()
    chk, _ = check_cleaned(cleaned, cells, now)
    assert abs(chk.length - dijkstra(now, (0, 0), (4, 4))) < TOL


def test_searcher_results_unchanged_by_cleanup():
    """The clean-up reuses the searcher's scratch state: later queries must not notice."""
    g = grid(ERA_DETOUR)
    queries = [((0, 0), (7, 11)), ((6, 0), (1, 11)), ((1, 2), (6, 9))]
    ref = [find_path(g, a, b, algorithm=alg).cells for a, b in queries for alg in ("era", "astar")]
    s = Searcher(g)
    got = []
    for a, b in queries:
        for alg in ("era", "astar"):
            got.append(s.find(a, b, algorithm=alg).cells)
            cleanup_cells(got[-1], s, radius=1)
    assert all(np.array_equal(x, y) for x, y in zip(ref, got))


def test_generation_wrap():
    """White-box: the stamps are cleared when the generation counter is about to wrap."""
    g = grid(ERA_DETOUR)
    s = Searcher(g)
    want = s.find((0, 0), (7, 11), cleanup=True).cells
    s._gen = K.GEN_LIMIT - 4  # the search takes one stamp, the clean-up needs three more
    got = s.find((0, 0), (7, 11), cleanup=True)
    check_result(got, g, (0, 0), (7, 11))
    assert np.array_equal(got.cells, want) and s._gen < 10


def test_short_paths_and_trivial():
    g = np.zeros((3, 3), dtype=bool)
    s = Searcher(g)
    for cells in ([(1, 1)], [(1, 1), (1, 2)], [(0, 0), (1, 1), (2, 2)]):
        out = cleanup_cells(np.array(cells), s)
        assert out.tolist() == [list(c) for c in cells]


def test_bad_input():
    g = np.zeros((4, 4), dtype=bool)
    g[2, 2] = True
    s = Searcher(g)
    with pytest.raises(SearchError, match=r"cells\[1\] \(2, 2\) is outside the grid or blocked"):
        cleanup_cells(np.array([(1, 1), (2, 2)]), s)
    with pytest.raises(SearchError, match=r"cells\[1\] \(5, 0\)"):
        cleanup_cells(np.array([(0, 0), (5, 0)]), s)
    with pytest.raises(SearchError, match=r"step from cells\[0\] \(0, 0\) to cells\[1\] \(0, 2\)"):
        cleanup_cells(np.array([(0, 0), (0, 2)]), s)
    with pytest.raises(SearchError, match=r"\(n, 2\) integer array"):
        cleanup_cells(np.array([(0, 0, 0)]), s)
    with pytest.raises(SearchError, match=r"\(n, 2\) integer array"):
        cleanup_cells(np.zeros((0, 2), dtype=np.int64), s)
    with pytest.raises(SearchError, match="cleanup radius must be an int >= 0"):
        cleanup_cells(np.array([(0, 0)]), s, radius=-1)
    with pytest.raises(SearchError, match="cleanup passes must be an int >= 0"):
        cleanup_cells(np.array([(0, 0)]), s, passes=True)
    g2 = np.zeros((2, 2), dtype=bool)
    g2[1, 0] = True
    with pytest.raises(SearchError, match="not a legal move"):  # the diagonal cuts (1, 0)
        cleanup_cells(np.array([(0, 0), (1, 1)]), Searcher(g2))
    assert cleanup_cells(np.array([(0, 0), (1, 1)]), Searcher(g2, corner_cutting=True)).tolist() == [[0, 0], [1, 1]]
    fb = np.zeros((4, 4), dtype=np.uint16)
    fb[0, 0] = 1  # move 0 (0, +1) out of (0, 0) forbidden
    s = Searcher(g, forbidden_moves=fb)
    with pytest.raises(SearchError, match="not a legal move"):
        cleanup_cells(np.array([(0, 0), (0, 1)]), s)


# --------------------------------------------------------------------------------------
# MovingAI maps (skipped when ../shared is absent): a few scenarios per map
# --------------------------------------------------------------------------------------
MOVINGAI = FsPath(__file__).resolve().parents[1].parent / "shared" / "benchmarks" / "movingai"


def load_map(path: FsPath) -> np.ndarray:
    """blocked[row, col]; `. G S` free (as tests/test_search.py reads them)."""
    lines = path.read_bytes().replace(b"\r", b"").split(b"\n")
    i = next(k for k, line in enumerate(lines) if line.strip() == b"map")
    head = dict(line.strip().partition(b" ")[::2] for line in lines[:i])
    h, w = int(head[b"height"]), int(head[b"width"])
    chars = np.frombuffer(b"".join(lines[i + 1:i + 1 + h]), dtype=np.uint8).reshape(h, w)
    return ~np.isin(chars, np.frombuffer(b".GS", dtype=np.uint8))


@pytest.mark.parametrize("name", ["maze512-4-0", "den312d", "32room_000"])
def test_movingai(name):
    mpath, spath = MOVINGAI / "maps" / f"{name}.map", MOVINGAI / "scen" / f"{name}.map.scen"
    if not (mpath.is_file() and spath.is_file()):
        pytest.skip(f"MovingAI map {name} not found under {MOVINGAI}")
    blocked = load_map(mpath)
    lines = [ln.split() for ln in spath.read_text().replace("\r", "").splitlines()[1:] if ln.strip()]
    s = Searcher(blocked)
    total_era = total_clean = 0.0
    for f in lines[::max(1, len(lines) // 6)][:6]:
        start, goal, optimal = (int(f[5]), int(f[4])), (int(f[7]), int(f[6])), float(f[8])
        era = s.find(start, goal)
        echk = check_result(era, blocked, start, goal)
        cleaned = cleanup_cells(era.cells, s)
        chk, _ = check_cleaned(cleaned, era.cells, blocked)
        assert chk.length >= optimal - 1e-5 and chk.length <= echk.length + TOL
        total_era += echk.length - optimal
        total_clean += chk.length - optimal
    assert total_clean <= total_era


# --------------------------------------------------------------------------------------
# also without the JIT (NUMBA_DISABLE_JIT=1 pytest -m nojit)
# --------------------------------------------------------------------------------------
@pytest.mark.nojit
@pytest.mark.parametrize("radius", [0, 1])
def test_nojit_detour(radius):
    g = grid(ERA_DETOUR)
    s = Searcher(g)
    era = s.find((0, 0), (7, 11))
    cleaned = cleanup_cells(era.cells, s, radius=radius)
    chk, _ = check_cleaned(cleaned, era.cells, g)
    assert abs(chk.length - dijkstra(g, (0, 0), (7, 11))) < TOL
    res = find_path(g, (0, 0), (7, 11), cleanup=True)
    check_result(res, g, (0, 0), (7, 11))


@pytest.mark.nojit
def test_nojit_three_d_forbidden_corner():
    g = np.zeros((2, 4, 5), dtype=bool)
    g[0, 1, 1] = True
    fb = np.zeros(g.shape, dtype=np.uint16)
    fb[0, 0, 2] = 1 << 1
    cells = np.array([(0, 0, 0), (0, 0, 1), (0, 0, 2), (0, 0, 3), (0, 1, 3), (0, 2, 3), (1, 2, 3), (1, 3, 3),
                      (1, 3, 4)])
    for radius in (0, 2):
        for cc in (False, True):
            s = Searcher(g, corner_cutting=cc, forbidden_moves=fb)
            cleaned = cleanup_cells(cells, s, radius=radius)
            chk, orig = check_cleaned(cleaned, cells, g, corner_cutting=cc, forbidden=fb)
            opt = dijkstra(g, (0, 0, 0), (1, 3, 4), corner_cutting=cc, forbidden=fb)
            assert opt - TOL <= chk.cost < orig.cost
