"""The command line the search benchmarks write into their tables (`bench_search.repro_command`):
run from the repo's root, arguments quoted for the shell, the output folder relative to the
repo or OUT when it is a machine-local folder outside it; and the committed tables and
docs/benchmark.md name no machine-local path."""

from __future__ import annotations

import re
import shlex
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def B():
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import bench_search
    finally:
        sys.path.pop(0)
    return bench_search


def test_out_inside_the_repo_is_repo_relative(B, monkeypatch):
    monkeypatch.chdir(ROOT / "docs")  # relative --out values are relative to the current directory
    cmd, shown = B.repro_command("bench_search.py", ["--breakdown", "--out", "bench"], "bench")
    assert (cmd, shown) == ("PYTHONPATH=. python benchmarks/bench_search.py --breakdown --out docs/bench", "docs/bench")
    cmd, shown = B.repro_command("bench_search.py", ["--out=" + str(ROOT / "docs" / "bench")],
                                 str(ROOT / "docs" / "bench"))
    assert cmd.endswith("bench_search.py --out=docs/bench") and shown == "docs/bench"


def test_out_outside_the_repo_is_not_written_down(B, tmp_path):
    out = str(tmp_path / "mai")
    argv = ["--sizes", "--peers", "tcod AStar", "tcod CustomGraph", "--out", out]
    cmd, shown = B.repro_command("bench_search.py", argv, out)
    assert shown == B.SCRATCH and str(tmp_path) not in cmd
    assert cmd == "PYTHONPATH=. python benchmarks/bench_search.py --sizes --peers 'tcod AStar' 'tcod CustomGraph' --out OUT"
    # the peers' names come back as the arguments they were
    assert shlex.split(cmd)[3:] == argv[:-1] + ["OUT"]
    cmd, shown = B.repro_command("bench_cleanup.py", ["--ou", out, "--quick"], out)  # an abbreviation
    assert cmd.endswith("bench_cleanup.py --ou OUT --quick") and shown == B.SCRATCH


def test_default_out_is_left_out(B, monkeypatch, tmp_path):
    monkeypatch.chdir(ROOT)
    assert B.repro_command("bench_search.py", [], "docs/bench") == (
        "PYTHONPATH=. python benchmarks/bench_search.py", "docs/bench")
    monkeypatch.chdir(tmp_path)  # the default folder, but under another directory: said
    assert B.repro_command("bench_search.py", ["--quick"], "docs/bench")[0].endswith("--quick --out OUT")


def test_committed_tables_name_no_machine_local_path():
    files = sorted((ROOT / "docs" / "bench").glob("*.md")) + [ROOT / "docs" / "benchmark.md"]
    local = re.compile(r"(?<![\w.])/(tmp|home|root|work)/")
    hits = [f"{f.relative_to(ROOT)}:{i}" for f in files
            for i, line in enumerate(f.read_text().splitlines(), 1) if local.search(line)]
    assert not hits
