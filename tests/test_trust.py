"""Resource limits, interruption and unwritable outputs: refused up front, nothing half-written."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import pytest

import era_route as er
from era_route import resources
from test_cli import invoke

ROOT = Path(__file__).resolve().parent.parent
TINY = ROOT / "designs" / "tiny.json"


def one_line_error(r, code: int, *needles: str) -> str:
    assert r.exit_code == code, r.output
    line = r.stderr.strip()
    assert line and "\n" not in line and "Traceback" not in r.output, r.stderr
    for n in needles:
        assert n in line, (n, line)
    return line


def big_design(n: int = 2000, nets: int = 600) -> dict:
    """n x n um on one layer, `nets` two-pin nets on a regular pattern (all routable)."""
    k = int(nets ** 0.5) + 1
    step = (n - 20) / k
    out = []
    for i in range(nets):
        x, y = 10.5 + (i % k) * step, 10.5 + (i // k) * step
        out.append({"name": f"n{i}", "pins": [{"at": [round(x), round(y) + 0.5]},
                                              {"at": [round(x + step / 2), round(y + step / 2) + 0.5]}]})
    return {"name": "big", "die": [0, 0, n, n], "grid": {"pitch": 1.0},
            "rules": {"wire_width": 0.4, "spacing": 0.4}, "nets": out}


# --------------------------------------------------------------------------- memory limit


def test_max_nodes_cli_refuses_up_front(tmp_path):
    out = tmp_path / "out"
    r = invoke(TINY, "-o", out, "--max-nodes", "500")
    line = one_line_error(r, 2, "tiny.json", "1 x 30 x 40 = 1,200 nodes", "bytes per node", "500", "--max-nodes")
    assert "MB" in line
    assert not out.exists()
    assert invoke(TINY, "-o", out, "-q", "--max-nodes", "1200").exit_code == 0  # at the limit: fine


@pytest.mark.parametrize("value", ["0", "-5"])
def test_max_nodes_must_be_positive(tmp_path, value):
    one_line_error(invoke(TINY, "-o", tmp_path / "o", "--max-nodes", value), 2, "--max-nodes")


def test_max_nodes_api():
    design = er.load_design(TINY)
    with pytest.raises(er.ResourceLimitError, match="1,200 nodes"):
        er.route(design, max_nodes=1000)
    assert not er.route(design, max_nodes=1200).failed


def test_default_limit_follows_available_memory(monkeypatch):
    design = er.load_design(TINY)
    monkeypatch.setattr(resources, "available_memory", lambda: 10_000)
    assert resources.default_max_nodes() == 0
    monkeypatch.setattr(resources, "available_memory", lambda: 1 << 30)
    assert resources.default_max_nodes() == (
        (int((1 << 30) * resources.MEMORY_FRACTION) - resources.FIXED_BYTES) // resources.BYTES_PER_NODE)
    monkeypatch.setattr(resources, "available_memory", lambda: 10_000)
    with pytest.raises(er.ResourceLimitError, match="of memory available"):
        er.check_grid_size(design)
    monkeypatch.setattr(resources, "available_memory", lambda: 1 << 30)
    assert er.check_grid_size(design) == 1200
    assert resources.available_memory() == 1 << 30


def test_real_available_memory_is_plausible():
    assert (64 << 20) < resources.available_memory() < (1 << 50)


@pytest.mark.parametrize("case", ["sparse", "big-obstacles-and-a-failed-net"])
def test_bytes_per_node_bounds_the_real_allocation(case):
    """The peak allocation of a whole route() stays within the estimate the limit uses."""
    d = big_design(600, nets=30)
    d["layers"] = [{"name": "M1", "gds": [10, 0]}, {"name": "M2", "gds": [20, 0]}]
    if case != "sparse":  # two die-wide blocks (tiled rasterising) and a net they cut off
        d["obstacles"] = [{"rect": [0, 200, 600, 260], "layer": "M1"}, {"rect": [0, 200, 600, 260], "layer": "M2"}]
        d["nets"] = [n for n in d["nets"] if all(not 199 < p["at"][1] < 261 for p in n["pins"])]
        d["nets"].append({"name": "cut", "pins": [{"at": [300.5, 150.5]}, {"at": [300.5, 300.5]}]})
    design = er.load_design(d)
    er.warmup()
    tracemalloc.start()
    try:
        result = er.route(design)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    failed = {n.name for n in result.failed}
    assert (not failed) if case == "sparse" else ("cut" in failed)
    nodes = 2 * 600 * 600
    assert peak <= resources.BYTES_PER_NODE * nodes + resources.FIXED_BYTES, peak / nodes
    assert peak / nodes > resources.BYTES_PER_NODE / 4  # the bound is not absurdly loose either


# --------------------------------------------------------------------------- interruption


def test_interrupt_during_routing_writes_nothing(tmp_path, monkeypatch):
    real = er.route

    def interrupted(design, **kw):
        def progress(done, total, net):
            kw["progress"](done, total, net)
            if done == 2:
                raise KeyboardInterrupt
        return real(design, **{**kw, "progress": progress})

    monkeypatch.setattr(er, "route", interrupted)
    out = tmp_path / "deep" / "out"
    r = invoke(TINY, "-o", out)
    one_line_error(r, 130, "interrupted")
    assert not (tmp_path / "deep").exists()  # the folders it made for the output are gone again


def test_interrupt_inside_a_compiled_call_is_an_interrupt(tmp_path, monkeypatch):
    """A Ctrl-C that lands during a Numba kernel call surfaces as SystemError ("returned a
    result with an exception set") caused by the KeyboardInterrupt: still exit 130, one
    line, no output (not "internal error", exit 4; seen in test_real_sigint_while_routing)."""
    real = er.route

    def interrupted(design, **kw):
        def progress(done, total, net):
            kw["progress"](done, total, net)
            if done == 2:
                try:
                    raise KeyboardInterrupt
                except KeyboardInterrupt as ki:
                    raise SystemError("<function straighten_kernel> returned a result with an exception set") from ki
        return real(design, **{**kw, "progress": progress})

    monkeypatch.setattr(er, "route", interrupted)
    out = tmp_path / "deep" / "out"
    r = invoke(TINY, "-o", out)
    one_line_error(r, 130, "interrupted")
    assert not (tmp_path / "deep").exists()


def test_interrupt_while_writing_leaves_no_partial_file(tmp_path, monkeypatch):
    """Ctrl-C in the middle of writing a file (its bytes are in the temporary file, not yet
    synced and renamed): that file does not appear, no temporary is left, the ones before
    it are whole."""
    calls = []
    real_fsync = os.fsync

    def fsync(fd):
        calls.append(fd)
        if len(calls) == 2:  # the second file written through atomic_write
            raise KeyboardInterrupt
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    out = tmp_path / "out"
    r = invoke(TINY, "-o", out, "--formats", "gds,def,json,svg")
    one_line_error(r, 130, "interrupted")
    names = sorted(p.name for p in out.iterdir())
    assert len(calls) == 2 and not [n for n in names if ".tmp" in n], names
    assert names == ["tiny.gds", "tiny.lyp"], names  # the LEF (after the GDS's .lyp) was cut short
    assert er.check_gds(er.load_design(TINY), out / "tiny.gds").ok  # complete, not truncated


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_real_sigint_while_routing(tmp_path):
    """A real Ctrl-C (SIGINT) once routing has begun: exit 130, one line, nothing left behind."""
    src = tmp_path / "big.json"
    src.write_text(json.dumps(big_design()))
    out = tmp_path / "out"
    env = dict(os.environ, COLUMNS="100", NO_COLOR="1")
    # as from a terminal: SIGINT at its default, even when the tests run as a background job
    # (a shell without job control starts those with SIGINT ignored, and children inherit that)
    proc = subprocess.Popen([sys.executable, "-m", "era_route", str(src), "-o", str(out), "-q"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while not out.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)  # the output folder appears once the design is loaded and checked
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, (proc.returncode, stdout, stderr)
    assert stderr.strip().count("\n") == 0 and "interrupted" in stderr and "Traceback" not in stderr
    assert not out.exists()


# --------------------------------------------------------------------------- unwritable output


def test_output_under_a_file(tmp_path):
    (tmp_path / "plain").write_text("keep")
    r = invoke(TINY, "-o", tmp_path / "plain" / "out")
    one_line_error(r, 2, "-o", "cannot write there")
    assert (tmp_path / "plain").read_text() == "keep"


@pytest.mark.skipif(not Path("/proc/self").exists(), reason="needs Linux /proc (not writable even by root)")
def test_output_in_unwritable_place(tmp_path):
    r = invoke(TINY, "-o", "/proc/era-route-test/out")
    one_line_error(r, 2, "-o /proc/era-route-test/out", "cannot write there")
    assert not Path("/proc/era-route-test").exists()


@pytest.mark.skipif(os.geteuid() == 0 if hasattr(os, "geteuid") else True,
                    reason="root may write into a read-only folder")
def test_output_in_read_only_folder(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        one_line_error(invoke(TINY, "-o", ro / "out"), 2, "cannot write there")
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o755)
