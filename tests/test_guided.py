"""Routing with guides: each net is searched in its global-route corridor first
(`route(guides="global")`, `--global-route`) or in another tool's guides (`--guide FILE`,
ISPD 2018 format), and searched as without guides where the corridor holds no way."""

from __future__ import annotations

from pathlib import Path

import era_route as er
from era_route.guides import read_guides
from era_route.router import Router
from test_cli import invoke
from test_route import assert_consistent, grid_problems

ROOT = Path(__file__).resolve().parent.parent
BOARD = ROOT / "designs" / "board2.json"


def _clean(design, result, tmp_path):
    assert_consistent(design, result)
    assert grid_problems(design, result) == []
    files = er.write_all(result, tmp_path, ["gds", "def"])
    for report in (er.check_gds(design, files["gds"]), er.check_def(design, files["def"], [files["lef"]])):
        assert report.ok, report.summary()
    return files


def test_global_route_corridors_route_clean_and_write_their_guides(tmp_path):
    d = er.load_design(BOARD)
    plain = er.route(d)
    guided = er.route(d, guides="global")
    assert len(guided.failed) == len(plain.failed) == 0
    found, beyond = guided.corridor_searches
    assert found > beyond > 0  # most connections stay in their corridor, some are searched beyond it
    files = _clean(d, guided, tmp_path)
    assert files["guide"].name == f"{d.name}.guide"
    back = read_guides(files["guide"], d)
    assert back == guided.guides and set(back) == {n.name for n in d.nets}
    assert er.route(d, guides="global").guides == guided.guides  # deterministic
    assert "guides" not in er.report_dict(plain) and er.report_dict(guided)["guides"]["from"] == "global route"


def test_a_guide_file_is_a_corridor_and_the_search_leaves_it_when_it_must(tmp_path):
    d = er.load_design(BOARD)
    guides = er.route(d, guides="global").guides
    router = Router(d)
    router.use_guides(guides)
    assert all(c is not None for c in router.corridors)
    # one net's guide cut to a single GCell far from its pins: its search leaves the corridor
    name = d.nets[0].name
    cut = dict(guides, **{name: [(0, 0, 0, 1000, 1000)]})
    result = er.route(d, guides=cut)
    assert not result.failed
    _clean(d, result, tmp_path)
    assert er.report_dict(result)["guides"]["from"] == "file"


def test_cli_global_route_and_guide(tmp_path):
    out = tmp_path / "a"
    r = invoke(BOARD, "-o", out, "--global-route", "-q")
    assert r.exit_code == 0, r.output
    guide = out / "board2.guide"
    assert guide.is_file()
    r = invoke(BOARD, "-o", tmp_path / "b", "--guide", guide, "-q")
    assert r.exit_code == 0, r.output
    assert not (tmp_path / "b" / "board2.guide").exists()  # read, not written
    bad = tmp_path / "bad.guide"
    bad.write_text("clk\n(\n0 0 10 10 NOPE\n)\n")
    r = invoke(BOARD, "-o", tmp_path / "c", "--guide", bad)
    assert r.exit_code == 2 and "bad.guide:3" in r.output and "Traceback" not in r.output
    assert not (tmp_path / "c").exists()
    r = invoke(BOARD, "-o", tmp_path / "d", "--guide", guide, "--global-route")
    assert r.exit_code == 2 and "exclude each other" in r.output
