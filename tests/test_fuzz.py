"""Property-based fuzzing of the whole tool.

* Random valid designs (rects, triangles and L-shaped polygons with 45-degree and arbitrary
  edges, one or two layers, point and pad pins): every routed result passes the independent
  checker on its GDS and on its DEF + LEF, and routing the same design twice gives byte-identical files.
* Random corruptions of a valid design file (wrong types, NaN, huge numbers, missing and
  unknown keys, truncated JSON): the loader either accepts it or raises `DesignError` with a
  one-line message; nothing else escapes, and what it accepts routes without an exception.

The number of examples is bounded for the test run; set ERA_ROUTE_FUZZ_EXAMPLES (e.g. 500)
to fuzz longer on demand.
"""

from __future__ import annotations

import copy
import json
import math
import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import era_route as er
from designgen import designs as random_designs
from test_route import assert_consistent, grid_problems

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = int(os.environ.get("ERA_ROUTE_FUZZ_EXAMPLES", "0"))
SLOW = settings(max_examples=EXAMPLES or 12, deadline=None, derandomize=not EXAMPLES,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
FAST = settings(max_examples=EXAMPLES or 150, deadline=None, derandomize=not EXAMPLES,
                suppress_health_check=[HealthCheck.too_slow])


def _files(result: er.RoutingResult, out: Path) -> dict[str, bytes]:
    er.write_all(result, out, ["gds", "def", "json", "svg"])
    return {p.name: p.read_bytes() for p in sorted(out.iterdir()) if not p.name.endswith(".timings.json")}


@SLOW
@given(random_designs(max_obstacles=5, max_polygons=4, max_nets=7, size=(15, 45), per_layer=True))
def test_random_designs_route_clean_and_reproducibly(tmp_path_factory, d):
    design = er.load_design(d)
    result = er.route(design)
    assert_consistent(design, result)
    assert grid_problems(design, result) == []  # every wire on legal nodes and moves
    out = tmp_path_factory.mktemp("a")
    first = _files(result, out)
    failed = [n.name for n in result.failed]
    report = er.check_gds(design, out / f"{design.name}.gds", failed_nets=failed)
    assert report.ok, report.summary()
    report = er.check_def(design, out / f"{design.name}.def", [out / f"{design.name}.lef"], failed_nets=failed)
    assert report.ok, report.summary()
    for n in result.failed:  # a failed net is reported with a reason, never silently
        assert n.reason and n.reason.strip()
    again = _files(er.route(er.load_design(copy.deepcopy(d))), tmp_path_factory.mktemp("b"))
    assert first == again


# --------------------------------------------------------------------------- corrupted input

BASE = json.loads((ROOT / "designs" / "tiny.json").read_text())
VALUES = st.sampled_from([None, True, False, 0, -1, 1, 0.5, 1e308, -1e308, "x", "", [], {}, [1, 2],
                          [1, 2, 3, 4], {"k": 1}, 1e-300, 2**63, "M1", [0, 0, 1, 1]])


def _leaves(obj, path=()):
    yield path
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _leaves(v, path + (i,))


PATHS = list(_leaves(BASE))


@st.composite
def corrupted(draw):
    d = copy.deepcopy(BASE)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(PATHS))
        if not path:
            continue
        parent = d
        try:
            for key in path[:-1]:
                parent = parent[key]
            key = path[-1]
            action = draw(st.integers(0, 3))
            if action == 0 and isinstance(parent, dict):
                del parent[key]
            elif action == 1 and isinstance(parent, dict):
                parent[key + "_x" if isinstance(key, str) else "extra"] = draw(VALUES)
            elif action == 2 and isinstance(parent, list):
                parent.append(draw(VALUES))
            else:
                parent[key] = draw(VALUES)
        except (KeyError, IndexError, TypeError):
            continue  # an earlier edit removed this part
    return d


def _load_or_design_error(source) -> er.Design | None:
    try:
        return er.load_design(source)
    except er.DesignError as exc:
        text = str(exc)
        assert text and "\n" not in text, repr(text)
        return None


@FAST
@given(corrupted())
def test_corrupted_dicts_give_design_errors_only(d):
    design = _load_or_design_error(d)
    if design is not None:
        assert d != BASE or design.name == "tiny"


@FAST
@given(corrupted(), st.sampled_from(["as-is", "nan", "truncate", "inf"]))
def test_corrupted_files_give_design_errors_only(tmp_path_factory, d, how):
    text = json.dumps(d, allow_nan=True)
    if how == "nan":
        text = text.replace("0.4", "NaN", 1)
    elif how == "inf":
        text = text.replace("40", "Infinity", 1)
    elif how == "truncate":
        text = text[: len(text) * 2 // 3]
    src = tmp_path_factory.mktemp("c") / "d.json"
    src.write_text(text)
    before = src.read_bytes()
    _load_or_design_error(src)
    assert src.read_bytes() == before  # never modified


@settings(max_examples=EXAMPLES or 6, deadline=None, derandomize=not EXAMPLES)
@given(corrupted())
def test_accepted_corruptions_route(d):
    """What the loader accepts, the router routes: failed nets at worst, never an exception."""
    design = _load_or_design_error(d)
    if design is None:
        return
    result = er.route(design)
    assert_consistent(design, result)
    assert grid_problems(design, result) == []
    assert all(math.isfinite(n.length) for n in result.nets)


@pytest.mark.parametrize("text", ["", " ", "\n", "[]", "null", "42", '"design"', "{", "{}"])
def test_degenerate_files(tmp_path, text):
    src = tmp_path / "d.json"
    src.write_text(text)
    with pytest.raises(er.DesignError) as ei:
        er.load_design(src)
    assert "\n" not in str(ei.value)
