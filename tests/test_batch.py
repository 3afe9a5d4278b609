"""Tests of batch routing (era_route.batch, `era-route batch`): local processes and a real
Dask LocalCluster (processes on 127.0.0.1, started here), byte-identical outputs, skipping,
and failures that stay with their design.

Crash injection. A worker crash is simulated without any hook in era-route: the processes
that should crash get a `sitecustomize.py` on their PYTHONPATH (Python imports it at start
up), which wraps `era_route.route` so that a design named "boom" ends its process with
`os._exit(70)`; every other design goes through the real router. Only processes started
with that environment carry it: the CLI run in a subprocess (and its workers), and the
workers of the LocalCluster below. A design named "boom" routes fine anywhere else.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import era_route as er
from era_route.batch import (STAMP, BatchError, BatchOptions, expand_designs, fingerprint, route_batch)

ROOT = Path(__file__).resolve().parent.parent
TINY = ROOT / "designs" / "tiny.json"
ROUTED = {"alpha": "ok", "beta": "ok", "gamma": "ok", "walled": "failed-nets"}

SITECUSTOMIZE = '''\
"""Test-only crash injection (tests/test_batch.py): a design named "boom" kills its process."""
import os

import era_route

_route = era_route.route


def route(design, **kwargs):
    if design.name == "boom":
        os._exit(70)
    return _route(design, **kwargs)


era_route.route = route
'''


def _tiny() -> dict:
    return json.loads(TINY.read_text())


def _write(folder: Path, stem: str, data: dict | str) -> Path:
    p = folder / f"{stem}.json"
    p.write_text(data if isinstance(data, str) else json.dumps(data, indent=1))
    return p


def make_designs(folder: Path) -> None:
    """Four routable variants of designs/tiny.json (one with a net that cannot route) and
    one bad design."""
    folder.mkdir(parents=True, exist_ok=True)
    t = _tiny()
    _write(folder, "alpha", {**t, "name": "alpha"})
    _write(folder, "beta", {**t, "name": "beta", "nets": t["nets"][1:]})
    _write(folder, "gamma", {**t, "name": "gamma", "nets": t["nets"][:2], "die": [0, 0, 44, 32]})
    walls = [[33, 17, 40, 17.6], [33, 23.4, 40, 24], [33, 17, 33.6, 24], [39.4, 17, 40, 24]]
    _write(folder, "walled", {**t, "name": "walled", "obstacles": t["obstacles"] + [{"rect": r} for r in walls],
                              "nets": t["nets"][:2] + [{"name": "trapped",
                                                        "pins": [{"at": [36.5, 20.5]}, {"at": [22.5, 5.5]}]}]})
    bad = {**t, "name": "bad", "nets": [t["nets"][0], {"name": "x", "pins": [{"at": [3.5, 2.5]}, {"at": "here"}]}]}
    _write(folder, "bad", bad)


def outputs(folder: Path) -> dict[str, bytes]:
    """The reproducible output files of one design folder (timings.json holds wall times)."""
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())
            if p.is_file() and not p.name.endswith(".timings.json") and p.name != STAMP}


@pytest.fixture(scope="module")
def designs(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("designs")
    make_designs(folder)
    return folder


@pytest.fixture(scope="module")
def local_run(designs, tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    seen = []
    result = route_batch([designs], out, jobs=2, on_result=lambda o, done, total: seen.append((o.name, done, total)))
    return result, out, seen


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A real LocalCluster: 2 worker processes of 1 thread on 127.0.0.1, no dashboard. Its
    workers carry the crash injection (a dying worker is not retried on another one, and
    each worker takes one task at a time, so a crash kills only the task that caused it)."""
    import dask  # a test dependency (era-route[test] includes era-route[dask]): never skipped
    import distributed
    inject = tmp_path_factory.mktemp("inject")
    (inject / "sitecustomize.py").write_text(SITECUSTOMIZE)
    old = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join([str(inject)] + ([old] if old else []))
    try:
        with dask.config.set({"distributed.scheduler.allowed-failures": 0,
                              "distributed.scheduler.worker-saturation": 1.0}):
            lc = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                          dashboard_address=None, silence_logs=50)
    finally:
        if old is None:
            del os.environ["PYTHONPATH"]
        else:
            os.environ["PYTHONPATH"] = old
    try:
        yield lc
    finally:
        lc.close()


# --------------------------------------------------------------------------- finding designs


def test_expand_designs(tmp_path):
    make_designs(tmp_path / "d")
    (tmp_path / "d" / "notes.txt").write_text("not a design")
    names = [p.stem for p in expand_designs([tmp_path / "d"])]
    assert names == ["alpha", "bad", "beta", "gamma", "walled"]
    # a glob, a repeat (dropped) and a file that does not exist (kept: routing reports it)
    got = expand_designs([str(tmp_path / "d" / "[ab]*.json"), tmp_path / "d" / "alpha.json", tmp_path / "none.json"])
    assert [p.name for p in got] == ["alpha.json", "bad.json", "beta.json", "none.json"]
    with pytest.raises(BatchError, match="no file matches"):
        expand_designs([str(tmp_path / "d" / "*.gds")])
    (tmp_path / "empty").mkdir()
    with pytest.raises(BatchError, match="no \\*.json"):
        expand_designs([tmp_path / "empty"])
    (tmp_path / "other").mkdir()
    _write(tmp_path / "other", "alpha", _tiny())
    with pytest.raises(BatchError, match="both write into <out>/alpha/"):
        expand_designs([tmp_path / "d", tmp_path / "other" / "alpha.json"])


def test_fingerprint_covers_bytes_options_and_version():
    raw = TINY.read_bytes()
    base = fingerprint(raw, BatchOptions())
    assert base == fingerprint(raw, BatchOptions(formats=("svg", "json", "def", "gds")))  # order-free
    assert base != fingerprint(raw + b" ", BatchOptions())
    assert base != fingerprint(raw, BatchOptions(algorithm="astar"))
    assert base != fingerprint(raw, BatchOptions(order="name"))
    assert base != fingerprint(raw, BatchOptions(formats=("gds",)))
    assert base == fingerprint(raw, BatchOptions(max_nodes=10**9))  # does not change the outputs
    with pytest.raises(ValueError, match="algorithm"):
        BatchOptions(algorithm="dijkstra")


# --------------------------------------------------------------------------- local processes


def test_local_batch(local_run, designs):
    result, out, seen = local_run
    by = {o.name: o for o in result.outcomes}
    assert [o.name for o in result.outcomes] == ["alpha", "bad", "beta", "gamma", "walled"]
    assert {n: by[n].status for n in ROUTED} == ROUTED
    assert result.exit_code == 2  # bad input outranks failed nets
    # streamed: one call per design, counting up to the total
    assert sorted(n for n, _, _ in seen) == sorted(by) and [d for _, d, _ in seen] == [1, 2, 3, 4, 5]
    # the bad design: its one-line error, exactly as loading it alone gives it; nothing written
    with pytest.raises(er.DesignError) as exc:
        er.load_design(designs / "bad.json")
    assert by["bad"].status == "bad-input" and by["bad"].error == str(exc.value)
    assert "nets[1].pins[1]" in by["bad"].error and "\n" not in by["bad"].error
    assert not (out / "bad").exists()
    # the others: figures, and the layout passes the independent checker
    for name in ROUTED:
        o = by[name]
        report = json.loads((out / name / f"{name}.report.json").read_text())
        assert (o.nets, o.routed, o.failed, o.vias) == (report["totals"]["nets"], report["totals"]["routed"],
                                                        report["totals"]["failed"], report["totals"]["vias"])
        assert o.length_um == pytest.approx(report["totals"]["length_um"])
        design = er.load_design(designs / f"{name}.json")
        failed = [n["name"] for n in report["nets"] if n["status"] != "routed"]
        assert er.check_gds(design, out / name / f"{name}.gds", failed_nets=failed).ok
    assert by["walled"].failed == 1 and by["alpha"].failed == 0
    # no temporary files left anywhere
    assert not [p for p in out.rglob("*") if ".tmp" in p.name]


def test_summary_files(local_run):
    result, out, _ = local_run
    summary = json.loads((out / "batch-summary.json").read_text())
    assert summary == result.summary()
    assert summary["exit_code"] == 2 and summary["options"] == {
        "algorithm": "era", "order": "hpwl", "formats": ["gds", "def", "json", "svg"], "seed": 0, "ripup": True,
        "ripup_passes": 3, "cleanup": True}
    assert summary["totals"]["designs"] == 5 and summary["totals"]["bad-input"] == 1
    assert summary["totals"]["failed-nets"] == 1 and summary["totals"]["ok"] == 3
    assert "time" not in (out / "batch-summary.json").read_text()  # times only in the csv
    rows = list(csv.DictReader((out / "batch-summary.csv").open()))
    assert [r["name"] for r in rows] == [d["name"] for d in summary["designs"]]
    for r, d in zip(rows, summary["designs"]):
        assert (r["status"], int(r["nets"]), int(r["failed"]), int(r["vias"])) == (d["status"], d["nets"],
                                                                                   d["failed"], d["vias"])
        assert float(r["time_s"]) >= 0 and float(r["cpu_s"]) >= 0 and (r["error"] or None) == d["error"]


def test_outputs_equal_a_single_design_run(local_run, designs, tmp_path):
    _, out, _ = local_run
    for name in ROUTED:
        single = tmp_path / name
        er.write_all(er.route(er.load_design(designs / f"{name}.json")), single)
        assert outputs(out / name) == outputs(single)
        assert set(outputs(single)) == {f"{name}.{x}" for x in ("gds", "lyp", "def", "lef", "report.json", "svg")}
        assert (out / name / f"{name}.timings.json").is_file()


def test_rerun_skips_and_force_reroutes(tmp_path):
    folder = tmp_path / "d"
    folder.mkdir()
    t = _tiny()
    _write(folder, "one", {**t, "name": "one"})
    _write(folder, "two", {**t, "name": "two", "nets": t["nets"][:2]})
    out = tmp_path / "out"
    first = route_batch([folder], out, jobs=1)
    assert [o.status for o in first.outcomes] == ["ok", "ok"]
    stamp = {n: (out / n / f"{n}.gds").stat().st_mtime_ns for n in ("one", "two")}

    again = route_batch([folder], out, jobs=1)
    assert [o.status for o in again.outcomes] == ["skipped", "skipped"]
    assert [o.previous for o in again.outcomes] == ["ok", "ok"] and again.exit_code == 0
    for a, b in zip(first.outcomes, again.outcomes):  # the figures of the run that wrote them
        assert (a.nets, a.routed, a.length_um, a.vias, a.files) == (b.nets, b.routed, b.length_um, b.vias, b.files)
    assert {n: (out / n / f"{n}.gds").stat().st_mtime_ns for n in stamp} == stamp

    # a changed design, other options, a missing output file, or force: rerouted
    _write(folder, "two", {**t, "name": "two", "nets": t["nets"][1:3]})
    assert [o.status for o in route_batch([folder], out, jobs=1).outcomes] == ["skipped", "ok"]
    (out / "one" / "one.svg").unlink()
    assert [o.status for o in route_batch([folder], out, jobs=1).outcomes] == ["ok", "skipped"]
    assert (out / "one" / "one.svg").is_file()
    other = route_batch([folder], out, jobs=1, options=BatchOptions(algorithm="astar"))
    assert [o.status for o in other.outcomes] == ["ok", "ok"]
    forced = route_batch([folder], out, jobs=1, options=BatchOptions(algorithm="astar"), force=True)
    assert [o.status for o in forced.outcomes] == ["ok", "ok"]
    assert (out / "one" / "one.gds").stat().st_mtime_ns > stamp["one"]


# --------------------------------------------------------------------------- Dask


def test_dask_cluster_equals_local(cluster, local_run, designs, tmp_path):
    result, out, _ = local_run
    out_dask = tmp_path / "dask"
    seen = []
    dres = route_batch([designs], out_dask, scheduler=cluster.scheduler_address,
                       on_result=lambda o, done, total: seen.append(o.name))
    assert sorted(seen) == sorted(o.name for o in result.outcomes)
    assert [o.summary() for o in dres.outcomes] == [o.summary() for o in result.outcomes]
    assert (out_dask / "batch-summary.json").read_bytes() == (out / "batch-summary.json").read_bytes()
    for name in ROUTED:
        assert outputs(out_dask / name) == outputs(out / name)
    assert not (out_dask / "bad").exists()


def test_dask_worker_crash_fails_only_its_design(cluster, tmp_path):
    folder = tmp_path / "d"
    folder.mkdir()
    t = _tiny()
    _write(folder, "alpha", {**t, "name": "alpha"})
    _write(folder, "boom", {**t, "name": "boom"})
    _write(folder, "gamma", {**t, "name": "gamma", "nets": t["nets"][:2]})
    res = route_batch([folder], tmp_path / "out", scheduler=cluster.scheduler_address)
    by = {o.name: o for o in res.outcomes}
    assert (by["alpha"].status, by["boom"].status, by["gamma"].status) == ("ok", "crashed", "ok")
    assert "worker process died" in by["boom"].error and res.exit_code == 4
    assert not (tmp_path / "out" / "boom").exists() and (tmp_path / "out" / "gamma" / "gamma.gds").is_file()


# --------------------------------------------------------------------------- the CLI


def cli(*args):
    from typer.testing import CliRunner

    from era_route.cli import app

    result = CliRunner().invoke(app, ["batch", *map(str, args)])
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result


def test_cli_exit_codes_and_rerun(designs, tmp_path):
    clean = [designs / "alpha.json", designs / "gamma.json"]
    out = tmp_path / "out"
    r = cli(*clean, "-o", out, "--jobs", "2")
    assert r.exit_code == 0, r.output
    assert [ln.split()[0] for ln in r.stdout.splitlines() if ln.startswith(("ok", "skipped"))] == ["ok", "ok"]
    assert f"wrote {out / 'batch-summary.json'}" in r.stdout
    # up to date: skipped (still exit 0); --force reroutes
    r = cli(*clean, "-o", out)
    assert r.exit_code == 0 and r.stdout.count("skipped") >= 2 and "\nok " not in r.stdout
    r = cli(str(designs / "[ag]*.json"), "-o", out, "--force", "-q")
    assert (r.exit_code, r.stdout, r.stderr) == (0, "", "")
    assert json.loads((out / "batch-summary.json").read_text())["totals"]["ok"] == 2
    # failed nets: 1; with bad input too: 2 (the bad design named on stderr, even with -q)
    r = cli(designs / "walled.json", *clean, "-o", out, "-q")
    assert r.exit_code == 1 and "1 of 3 designs have failed nets" in r.stderr
    r = cli(designs, "-o", out, "-q")
    assert r.exit_code == 2 and r.stdout == ""
    assert r.stderr.count("\n") == 1 and "bad-input" in r.stderr and "nets[1].pins[1]" in r.stderr


def test_cli_refuses_before_routing(designs, tmp_path):
    out = tmp_path / "out"
    for args, message in [((str(tmp_path / "*.json"),), "no file matches"),
                          ((designs, "--jobs", "0"), "--jobs must be a positive integer"),
                          ((designs, "--algorithm", "bfs"), "--algorithm must be one of"),
                          ((designs, "--formats", "gds,pdf"), "--formats takes"),
                          ((designs, "--jobs", "2", "--scheduler", "tcp://127.0.0.1:9"), "--jobs is for local")]:
        r = cli(*args, "-o", out)
        assert r.exit_code == 2 and message in r.stderr, (args, r.output)
        assert "Traceback" not in r.output
    assert not out.exists()


# --------------------------------------------------------------------------- local worker crash


def test_local_worker_crash_fails_only_its_design(designs, tmp_path):
    """Through the real CLI in a subprocess whose processes carry the crash injection: the
    design that kills its worker is `crashed` (exit 4, which outranks bad input's 2), every
    other design is routed and written as without the crash."""
    folder = tmp_path / "d"
    folder.mkdir()
    t = _tiny()
    for name in ("alpha", "boom", "delta", "gamma"):
        _write(folder, name, {**t, "name": name})
    (folder / "bad.json").write_bytes((designs / "bad.json").read_bytes())
    inject = tmp_path / "inject"
    inject.mkdir()
    (inject / "sitecustomize.py").write_text(SITECUSTOMIZE)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(inject), os.environ.get("PYTHONPATH", "")]))
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "era_route", "batch", str(folder), "-o", str(out), "--jobs", "2",
                           "-q"], capture_output=True, text=True, env=env, timeout=600)
    assert proc.returncode == 4, proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    assert f"crashed     {folder / 'boom.json'}: its worker process died" in proc.stderr
    summary = json.loads((out / "batch-summary.json").read_text())
    assert {d["name"]: d["status"] for d in summary["designs"]} == {
        "alpha": "ok", "bad": "bad-input", "boom": "crashed", "delta": "ok", "gamma": "ok"}
    assert summary["exit_code"] == 4 and not (out / "boom").exists()
    single = tmp_path / "single"
    er.write_all(er.route(er.load_design(folder / "delta.json")), single)
    assert outputs(out / "delta") == outputs(single)


def test_changed_layout_file_is_not_up_to_date(tmp_path):
    """A design reading obstacles from a GDS is rerouted when that GDS changes."""
    import shutil

    folder = tmp_path / "d"
    folder.mkdir()
    shutil.copy(ROOT / "designs" / "macro.gds", folder / "macro.gds")
    shutil.copy(ROOT / "designs" / "macro.json", folder / "macro.json")
    out = tmp_path / "out"
    assert [o.status for o in route_batch([folder], out, jobs=1).outcomes] == ["ok"]
    assert [o.status for o in route_batch([folder], out, jobs=1).outcomes] == ["skipped"]
    with open(folder / "macro.gds", "ab") as fh:  # same design file, another layout file
        fh.write(b"\0\0\0\0")
    assert [o.status for o in route_batch([folder], out, jobs=1).outcomes] == ["ok"]
