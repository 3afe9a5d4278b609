"""The README's examples run as written: the design format example loads and routes clean,
and the ten-line API example executes."""

from __future__ import annotations

import json
import re
from pathlib import Path

import era_route as er

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def block(lang: str, after: str) -> str:
    start = README.index(after)
    m = re.compile(rf"```{lang}\n(.*?)```", re.S).search(README, start)
    assert m, f"no {lang} block after {after!r}"
    return m.group(1)


def test_design_example_loads_and_routes_clean(tmp_path):
    design = er.load_design(json.loads(block("json", "## The design format, by example")))
    result = er.route(design)
    assert not result.failed, [n.reason for n in result.failed]
    files = er.write_all(result, tmp_path, ["gds"])
    report = er.check_gds(design, files["gds"])
    assert report.ok, report.summary()


def test_api_example_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    code = block("python", "## The Python API").replace('"board2_routed"', repr(str(tmp_path / "out")))
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    assert scope["path"].found and scope["path"].cells[-1].tolist() == [63, 63]
    assert (tmp_path / "out" / "board2.gds").exists()
