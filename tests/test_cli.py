"""Tests of the `era-route` command line (era_route.cli).

A few runs go through a real subprocess (`python -m era_route`), to see exactly what a
user sees (exit code, stdout/stderr, no traceback); the rest use Typer's CliRunner on
`era_route.cli.app` in-process, which is much faster.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from era_route.check import check_gds
from era_route.cli import app
from era_route.design import load_design

ROOT = Path(__file__).resolve().parent.parent
TINY = ROOT / "designs" / "tiny.json"
ALL_FILES = {"tiny.gds", "tiny.lyp", "tiny.def", "tiny.lef", "tiny.report.json", "tiny.timings.json", "tiny.svg"}


def run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ, COLUMNS="100", NO_COLOR="1")
    return subprocess.run([sys.executable, "-m", "era_route", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=300)


def invoke(*args: str):
    result = CliRunner().invoke(app, [str(a) for a in args])
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result


def leftovers(directory: Path) -> list[str]:
    return [p.name for p in directory.iterdir() if p.name.startswith(".") and ".tmp" in p.name]


def tiny_dict() -> dict:
    return json.loads(TINY.read_text())


# --------------------------------------------------------------------------- normal runs


def test_subprocess_writes_every_format(tmp_path):
    out = tmp_path / "out"
    before = (TINY.read_bytes(), TINY.stat().st_mtime_ns)
    proc = run(TINY, "-o", out)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stdout + proc.stderr
    assert {p.name for p in out.iterdir()} == ALL_FILES
    assert leftovers(out) == []
    assert (TINY.read_bytes(), TINY.stat().st_mtime_ns) == before
    for name in sorted(ALL_FILES):
        assert f"wrote {out / name}" in proc.stdout
    report = json.loads((out / "tiny.report.json").read_text())
    assert report["design"] == "tiny" and report["algorithm"] == "era"
    assert report["totals"]["failed"] == 0 and report["totals"]["routed"] == 4
    assert check_gds(load_design(TINY), out / "tiny.gds").ok


def test_default_output_directory(tmp_path):
    design = tmp_path / "tiny.json"
    design.write_bytes(TINY.read_bytes())
    proc = run(design, "-q", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == ""
    out = tmp_path / "tiny_routed"
    assert {p.name for p in out.iterdir()} == ALL_FILES


@pytest.mark.parametrize("algorithm", ["era", "astar", "ra"])
def test_algorithms(tmp_path, algorithm):
    r = invoke(TINY, "-o", tmp_path, "-q", "--algorithm", algorithm, "--formats", "json")
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "tiny.report.json").read_text())["algorithm"] == algorithm


def test_formats_subset(tmp_path):
    r = invoke(TINY, "-o", tmp_path, "--formats", "gds,json")
    assert r.exit_code == 0, r.output
    assert {p.name for p in tmp_path.iterdir()} == {"tiny.gds", "tiny.lyp", "tiny.report.json", "tiny.timings.json"}


def test_formats_def_brings_lef(tmp_path):
    r = invoke(TINY, "-o", tmp_path, "-q", "--formats", " def ")
    assert r.exit_code == 0, r.output
    assert {p.name for p in tmp_path.iterdir()} == {"tiny.def", "tiny.lef"}


def test_quiet_prints_nothing(tmp_path):
    r = invoke(TINY, "-o", tmp_path, "-q")
    assert r.exit_code == 0
    assert r.stdout == ""
    assert r.stderr == ""
    assert {p.name for p in tmp_path.iterdir()} == ALL_FILES


def test_check_prints_ok(tmp_path):
    r = invoke(TINY, "-o", tmp_path, "--check")
    assert r.exit_code == 0, r.output
    assert "check: OK" in r.stdout


def test_check_needs_gds(tmp_path):
    out = tmp_path / "out"
    r = invoke(TINY, "-o", out, "-q", "--check", "--formats", "json")
    assert r.exit_code == 2
    assert "gds" in r.stderr
    assert not out.exists()  # refused before anything was routed or written


def test_cli_outputs_are_byte_identical(tmp_path):
    """The files a user gets from two runs are the same bytes (times go to timings.json)."""
    runs = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        r = invoke(TINY, "-o", out, "-q")
        assert r.exit_code == 0, r.output
        runs.append({p.name: p.read_bytes() for p in out.iterdir() if p.name != "tiny.timings.json"})
    assert runs[0] == runs[1]
    assert set(runs[0]) == ALL_FILES - {"tiny.timings.json"}
    timings = json.loads((tmp_path / "run0" / "tiny.timings.json").read_text())
    assert set(timings["phases"]) == {"load", "rasterise", "route", "write"}
    # the route phase's parts, in the order they ran, within it
    assert list(timings["route_phases"]) == ["first pass", "rip-up", "repair", "via shapes", "diagnosis"]
    assert 0 < sum(timings["route_phases"].values()) <= timings["phases"]["route"] + 1e-3
    assert set(timings["nets"]) == {"clk", "data_a", "data_b", "sense"}


def test_internal_error_is_one_line_exit_4(tmp_path, monkeypatch):
    import era_route

    def broken(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr(era_route, "route", broken)
    r = invoke(TINY, "-o", tmp_path / "out", "-q")
    assert r.exit_code == 4
    assert r.stderr.strip().count("\n") == 0 and "internal error" in r.stderr and "boom" in r.stderr


def test_help():
    r = invoke("--help")
    assert r.exit_code == 0
    assert "route" in r.stdout and "check" in r.stdout
    for args in (["route", "--help"], [TINY, "--help"]):
        r = invoke(*args)
        assert r.exit_code == 0
        assert "--algorithm" in r.stdout and "--order" in r.stdout and "--formats" in r.stdout


def test_route_subcommand_is_the_default(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert invoke(TINY, "-o", a, "-q").exit_code == 0
    assert invoke("route", TINY, "-o", b, "-q").exit_code == 0
    assert (a / "tiny.gds").read_bytes() == (b / "tiny.gds").read_bytes()


def test_order_option(tmp_path):
    r = invoke(TINY, "-o", tmp_path, "-q", "--order", "name", "--formats", "json")
    assert r.exit_code == 0, r.output
    report = json.loads((tmp_path / "tiny.report.json").read_text())
    assert report["order"] == "name"
    assert [n["name"] for n in report["nets"]] == sorted(n["name"] for n in report["nets"])


def test_rerun_overwrites_cleanly(tmp_path):
    for _ in range(2):
        r = invoke(TINY, "-o", tmp_path, "-q")
        assert r.exit_code == 0
    assert {p.name for p in tmp_path.iterdir()} == ALL_FILES
    assert leftovers(tmp_path) == []


# --------------------------------------------------------------------------- bad input


def _unknown_key(d):
    d["rules"]["spcing"] = 0.4
    return "rules.spcing"


def _pin_outside(d):
    d["nets"][1]["pins"][0]["at"] = [50, 15.5]
    return "nets[1].pins[0]"


def _negative_spacing(d):
    d["rules"]["spacing"] = -0.1
    return "rules.spacing"


def _bad_obstacle(d):
    d["obstacles"][1]["rect"] = [30, 4, 26, 14]
    return "obstacles[1].rect"


def _one_pin_net(d):
    d["nets"][2]["pins"] = d["nets"][2]["pins"][:1]
    return "nets[2].pins"


BAD = {
    "unknown-key": _unknown_key,
    "pin-outside-die": _pin_outside,
    "negative-spacing": _negative_spacing,
    "bad-rect": _bad_obstacle,
    "one-pin-net": _one_pin_net,
}


def _assert_bad_input(code: int, stdout: str, stderr: str, *needles: str) -> None:
    assert code == 2, (code, stdout, stderr)
    assert "Traceback" not in stdout + stderr
    lines = stderr.strip("\n").split("\n")
    assert len(lines) == 1 and lines[0].strip(), stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_design_exits_2(tmp_path, case):
    d = tiny_dict()
    where = BAD[case](d)
    src = tmp_path / "bad.json"
    src.write_text(json.dumps(d))
    out = tmp_path / "out"
    r = invoke(src, "-o", out)
    _assert_bad_input(r.exit_code, r.stdout, r.stderr, where)
    assert not out.exists()
    assert {p.name for p in tmp_path.iterdir()} == {"bad.json"}


def test_bad_design_subprocess(tmp_path):
    """The real process: one line on stderr with the JSON path, nothing created anywhere."""
    d = tiny_dict()
    where = _pin_outside(d)
    src = tmp_path / "bad.json"
    src.write_text(json.dumps(d))
    proc = run(src, cwd=tmp_path)  # default output directory would be ./tiny_routed
    _assert_bad_input(proc.returncode, proc.stdout, proc.stderr, where, "bad.json")
    assert proc.stdout == ""
    assert {p.name for p in tmp_path.iterdir()} == {"bad.json"}


def test_bad_json(tmp_path):
    src = tmp_path / "broken.json"
    src.write_text('{"name": "tiny",\n  "die": [0, 0, 40, 30],,\n}')
    out = tmp_path / "out"
    proc = run(src, "-o", out)
    _assert_bad_input(proc.returncode, proc.stdout, proc.stderr, "broken.json", "line 2")
    assert not out.exists()


def test_missing_file(tmp_path):
    out = tmp_path / "out"
    r = invoke(tmp_path / "nope.json", "-o", out)
    _assert_bad_input(r.exit_code, r.stdout, r.stderr, "nope.json", "not found")
    assert not out.exists()


def test_directory_as_design(tmp_path):
    out = tmp_path / "out"
    r = invoke(tmp_path, "-o", out)
    _assert_bad_input(r.exit_code, r.stdout, r.stderr)
    assert not out.exists()


def test_output_is_a_file(tmp_path):
    target = tmp_path / "taken"
    target.write_text("keep")
    r = invoke(TINY, "-o", target)
    _assert_bad_input(r.exit_code, r.stdout, r.stderr, "taken")
    assert target.read_text() == "keep"


@pytest.mark.parametrize("option,value", [("--algorithm", "bogus"), ("-a", "dijkstra"),
                                          ("--order", "bogus"), ("--formats", "gds,pdf"),
                                          ("--formats", ",")])
def test_bad_options_exit_2(tmp_path, option, value):
    out = tmp_path / "out"
    r = invoke(TINY, "-o", out, option, value)
    _assert_bad_input(r.exit_code, r.stdout, r.stderr, option.lstrip("-")[:1])
    assert value.split(",")[-1] in r.stderr or value == ","
    assert not out.exists()


def test_bad_algorithm_subprocess(tmp_path):
    proc = run(TINY, "-o", tmp_path / "out", "--algorithm", "bogus")
    _assert_bad_input(proc.returncode, proc.stdout, proc.stderr, "--algorithm", "bogus")
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------- failed nets


def unroutable(tmp_path: Path) -> Path:
    d = tiny_dict()
    d["name"] = "walled"
    # box the first data_a pin (3.5, 15.5) in with a closed wall of obstacles
    d["obstacles"] += [
        {"rect": [1, 13, 6, 14]}, {"rect": [1, 17, 6, 18]},
        {"rect": [1, 13, 2, 18]}, {"rect": [5, 13, 6, 18]},
    ]
    src = tmp_path / "walled.json"
    src.write_text(json.dumps(d, indent=2))
    return src


def test_unroutable_net_exits_1_and_writes(tmp_path):
    src = unroutable(tmp_path)
    before = (src.read_bytes(), src.stat().st_mtime_ns)
    out = tmp_path / "out"
    r = invoke(src, "-o", out, "--check")
    assert r.exit_code == 1, r.output
    names = {"walled.gds", "walled.lyp", "walled.def", "walled.lef", "walled.report.json", "walled.timings.json",
             "walled.svg", "walled.gds.lyrdb", "walled.def.lyrdb"}  # --check: a report database per layout
    assert {p.name for p in out.iterdir()} == names
    assert leftovers(out) == []
    assert "check: OK" in r.stdout  # the failed net is not an open
    report = json.loads((out / "walled.report.json").read_text())
    assert report["totals"]["failed"] == 1
    assert [f["name"] for f in report["failed"]] == ["data_a"] and report["failed"][0]["reason"]
    assert (src.read_bytes(), src.stat().st_mtime_ns) == before


def test_unroutable_net_quiet_subprocess(tmp_path):
    src = unroutable(tmp_path)
    out = tmp_path / "out"
    proc = run(src, "-o", out, "-q")
    assert proc.returncode == 1
    assert proc.stdout == ""
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip() == "era-route: 1 of 4 nets failed"
    assert len(list(out.iterdir())) == 7 and leftovers(out) == []


@pytest.mark.parametrize("args,needle", [(["--bogus"], "--bogus"), (["check"], "Missing argument"),
                                         ([str(TINY), "--max-nodes", "lots"], "--max-nodes"),
                                         (["batch"], "Missing argument")])
def test_usage_errors_are_one_line(args, needle):
    r = invoke(*args)
    assert r.exit_code == 2
    assert r.stderr.count("\n") == 1 and needle in r.stderr and "Usage" not in r.stderr, r.stderr


def test_bare_command_shows_help():
    r = invoke()
    assert r.exit_code == 0 and "route" in r.stdout and "check" in r.stdout and "batch" in r.stdout
