"""Batch routing: many designs in parallel, on local processes or a Dask cluster.

    import era_route.batch as eb
    result = eb.route_batch(["designs/"], "routed", jobs=2)          # local processes
    result = eb.route_batch(["a.json", "b.json"], "routed", scheduler="tcp://host:8786")
    result.exit_code, [o.status for o in result.outcomes]

Each design is routed by one task: the client reads and validates the design (so a bad
one is reported exactly as `era-route DESIGN` reports it), a worker routes it and renders
the outputs (`era_route.write_all` into a scratch folder, read back as bytes), and the
client writes them atomically into `out_dir/<file stem>/`. Workers therefore need neither
the design files nor the output folder: a Dask cluster on other machines needs only
era-route installed. One design failing - bad input, an exception in the router, or a
worker process dying (killed, out of memory) - fails that design alone.

Up to date: a design's folder holds `.era-route-batch.json` with a fingerprint (SHA-256 of
the design file's bytes, the options that change the outputs, and `era_route.__version__`);
a design whose fingerprint matches and whose files are all there is skipped unless
`force=True`. The fingerprint is written last, so an interrupted write is redone.

Local processes: `concurrent.futures.ProcessPoolExecutor` with the "forkserver" start
method (fresh, single-threaded server; "spawn" where there is none), never "fork". When a
worker dies the pool is broken and every unfinished design's future fails alike; those
designs are then rerouted each in a process of its own (`jobs` at a time), so the one that
kills its process is the only one reported `crashed`. On Dask the scheduler does that
(a task that kills `distributed.scheduler.allowed-failures` + 1 workers raises
`KilledWorker`).

This module imports only era-route's public API (and `era_route.outputs.atomic`).
"""

from __future__ import annotations

import csv
import glob
import hashlib
import io
import json
import math
import multiprocessing
import os
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import era_route as er
from era_route.outputs.atomic import atomic_write

__all__ = ["BatchOptions", "BatchResult", "DesignOutcome", "STATUSES", "expand_designs", "fingerprint",
           "route_batch"]

#: per-design status, and the exit code each one stands for (the batch's code is the largest)
STATUSES = {"ok": 0, "failed-nets": 1, "bad-input": 2, "crashed": 4, "skipped": 0}
STAMP = ".era-route-batch.json"  # the fingerprint file in each design's output folder
SUMMARY_JSON = "batch-summary.json"
SUMMARY_CSV = "batch-summary.csv"
CSV_FIELDS = ("name", "design", "status", "nets", "routed", "failed", "length_um", "vias", "time_s", "cpu_s", "error")


class BatchError(er.EraRouteError, ValueError):
    """The batch itself cannot start (no design matched, two designs would share a folder)."""


@dataclass(frozen=True)
class BatchOptions:
    """How every design of a batch is routed (the same options as `era-route DESIGN`)."""

    algorithm: str = "era"
    order: str = "hpwl"
    formats: tuple[str, ...] = tuple(er.DEFAULT_FORMATS)
    seed: int = 0  # of order "random"
    ripup: bool = True
    ripup_passes: int = 3
    cleanup: bool = True
    max_nodes: int | None = None  # refuse larger grids (None: what fits in memory); not in the fingerprint

    def __post_init__(self) -> None:
        if self.algorithm not in er.ALGORITHMS:
            raise ValueError(f"algorithm must be one of {', '.join(sorted(er.ALGORITHMS))}, got {self.algorithm!r}")
        if self.order not in er.ORDERS:
            raise ValueError(f"order must be one of {', '.join(er.ORDERS)}, got {self.order!r}")
        fmts = tuple(self.formats)
        bad = [f for f in fmts if f not in er.FORMATS]
        if bad or not fmts:
            raise ValueError(f"formats must be a non-empty list of {', '.join(er.FORMATS)}, got {list(fmts)!r}")
        object.__setattr__(self, "formats", tuple(f for f in er.FORMATS if f in fmts))  # canonical order

    def key(self) -> dict[str, Any]:
        """The options that change the outputs (part of the fingerprint and the summary)."""
        return {"algorithm": self.algorithm, "order": self.order, "formats": list(self.formats), "seed": self.seed,
                "ripup": self.ripup, "ripup_passes": self.ripup_passes, "cleanup": self.cleanup}


@dataclass
class DesignOutcome:
    """What happened to one design of a batch.

    status: "ok" (every net routed), "failed-nets" (outputs written, some net failed),
    "bad-input" (nothing written; `error` is the one-line reason, as `era-route DESIGN`
    gives it), "crashed" (the router raised or its worker process died; nothing written),
    "skipped" (outputs up to date; the figures are those of the run that wrote them, whose
    status is `previous`).
    """

    design: str  # the design file, as found
    name: str  # its output folder: out_dir / name (the file's stem)
    status: str
    nets: int = 0
    routed: int = 0
    failed: int = 0
    length_um: float = 0.0
    vias: int = 0
    time_s: float = 0.0  # load + route + render (0 when skipped or refused)
    cpu_s: float = 0.0  # the worker's CPU time for route + render
    worker: str = ""  # which worker routed it ("pid 1234" locally, the worker's address on Dask)
    error: str | None = None
    previous: str | None = None  # skipped: the status of the run that wrote the outputs
    files: list[str] = field(default_factory=list)  # written (or up-to-date) output files, sorted

    @property
    def exit_code(self) -> int:
        return STATUSES[self.previous if self.status == "skipped" else self.status]

    def summary(self) -> dict[str, Any]:
        """The deterministic part (no time), for batch-summary.json."""
        out: dict[str, Any] = {"name": self.name, "design": self.design, "status": self.status}
        if self.previous is not None:
            out["previous"] = self.previous
        out.update(nets=self.nets, routed=self.routed, failed=self.failed, length_um=_round(self.length_um),
                   vias=self.vias, error=self.error, files=list(self.files))
        return out


@dataclass
class BatchResult:
    """Every design's outcome, in the order the designs were given (files of a folder sorted)."""

    outcomes: list[DesignOutcome]
    out_dir: Path
    options: BatchOptions
    wall_s: float = 0.0

    @property
    def exit_code(self) -> int:
        """0 all routed cleanly (or up to date), 1 some net failed, 2 some design had bad input,
        4 a design crashed; the largest applies (4 > 2 > 1 > 0)."""
        return max((o.exit_code for o in self.outcomes), default=0)

    def counts(self) -> dict[str, int]:
        return {s: sum(o.status == s for o in self.outcomes) for s in STATUSES}

    def summary(self) -> dict[str, Any]:
        """batch-summary.json: deterministic (no times: those are in batch-summary.csv)."""
        routed = [o for o in self.outcomes if o.status in ("ok", "failed-nets", "skipped")]
        return {
            "era_route": er.__version__,
            "options": self.options.key(),
            "exit_code": self.exit_code,
            "totals": {"designs": len(self.outcomes), **self.counts(),
                       "nets": sum(o.nets for o in routed), "routed": sum(o.routed for o in routed),
                       "failed": sum(o.failed for o in routed),
                       "length_um": _round(sum(o.length_um for o in routed)),
                       "vias": sum(o.vias for o in routed)},
            "designs": [o.summary() for o in self.outcomes],
        }


def _round(v: float) -> float:
    r = round(float(v), 6) if math.isfinite(v) else 0.0
    return 0.0 if r == 0 else r


# --------------------------------------------------------------------------- inputs


def expand_designs(specs: Iterable[str | os.PathLike[str]]) -> list[Path]:
    """The design files named by `specs`: a file as given, a folder's *.json (sorted), a glob
    pattern's matches (sorted). Repeats are dropped (the first stays). A file that does not
    exist is kept (routing reports it as bad input); a folder without *.json or a pattern
    that matches nothing raises BatchError, as do two files with the same stem (their
    outputs would share a folder)."""
    out: list[Path] = []
    seen: set[Path] = set()
    for spec in specs:
        text = os.fspath(spec)
        p = Path(text)
        if p.is_dir():
            found = sorted(q for q in p.glob("*.json") if q.is_file())
            if not found:
                raise BatchError(f"{text}: folder holds no *.json design file")
        elif not p.exists() and any(c in text for c in "*?["):  # a glob pattern
            found = sorted(Path(m) for m in glob.glob(text, recursive=True) if Path(m).is_file())
            if not found:
                raise BatchError(f"{text}: no file matches this pattern")
        else:
            found = [p]
        for q in found:
            key = q.resolve()
            if key not in seen:
                seen.add(key)
                out.append(q)
    if not out:
        raise BatchError("no design given")
    stems: dict[str, Path] = {}
    for q in out:
        if q.stem in stems:
            raise BatchError(f"{stems[q.stem]} and {q} would both write into <out>/{q.stem}/: rename one")
        stems[q.stem] = q
    return out


def fingerprint(design_bytes: bytes, options: BatchOptions, inputs: Sequence[bytes] = ()) -> str:
    """SHA-256 of the design file's bytes, the bytes of the files it reads (`inputs`: the
    layout of `obstacles_from`), the output-changing options and the version."""
    h = hashlib.sha256()
    h.update(json.dumps({"era_route": er.__version__, **options.key()}, sort_keys=True).encode())
    for part in (design_bytes, *inputs):
        h.update(b"\0" + str(len(part)).encode() + b"\0")
        h.update(part)
    return h.hexdigest()


def _referenced_files(design_path: Path, raw: bytes) -> list[bytes]:
    """Bytes of the files a design file names (its `obstacles_from` layout), for the
    fingerprint; whatever cannot be read counts as empty (the loader reports it)."""
    try:
        spec = json.loads(raw).get("obstacles_from")
        name = spec.get("file") if isinstance(spec, dict) else None
        return [(design_path.parent / name).read_bytes()] if isinstance(name, str) and name else []
    except (ValueError, AttributeError, OSError, TypeError):
        return []


def _up_to_date(folder: Path, fp: str) -> dict[str, Any] | None:
    """The stored outcome if `folder` holds the outputs of fingerprint `fp`, else None."""
    try:
        stamp = json.loads((folder / STAMP).read_text(encoding="utf-8"))
        if stamp.get("fingerprint") != fp or stamp.get("status") not in ("ok", "failed-nets"):
            return None
        if not all((folder / f).is_file() for f in stamp["files"]):
            return None
        return stamp
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None


# --------------------------------------------------------------------------- the task


def route_one(design: er.Design, options: BatchOptions, t_load: float = 0.0) -> dict[str, Any]:
    """Route one design and render its outputs: what a worker runs.

    Returns a plain dict: status "ok" / "failed-nets" with the figures and `files` =
    {file name: bytes} (exactly what `write_all` writes), or status "crashed" with a
    one-line `error` if the router raised (a bug, or out of memory).
    """
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        result = er.route(design, algorithm=options.algorithm, order=options.order, max_nodes=options.max_nodes,
                          seed=options.seed, ripup=options.ripup, ripup_passes=options.ripup_passes,
                          cleanup=options.cleanup)
        result.timings = {"load": t_load, **result.timings}
        with tempfile.TemporaryDirectory(prefix="era-route-batch-") as tmp:
            t1 = time.perf_counter()
            written = er.write_all(result, tmp, [f for f in options.formats if f != "json"])
            result.timings["write"] = time.perf_counter() - t1
            if "json" in options.formats:  # last, so that its timings include the write (as the CLI)
                written.update(er.write_all(result, tmp, ["json"]))
            files = {p.name: p.read_bytes() for p in sorted(written.values())}
    except er.ResourceLimitError as exc:  # the worker's machine has less memory than the client's
        return {"status": "bad-input", "error": str(exc), "time_s": t_load + time.perf_counter() - t0}
    except MemoryError:
        return {"status": "crashed", "time_s": t_load + time.perf_counter() - t0,
                "error": "out of memory (the grid is too fine for this worker: try a coarser grid.pitch)"}
    except Exception as exc:  # a bug: one line, as the CLI gives it
        return {"status": "crashed", "time_s": t_load + time.perf_counter() - t0,
                "error": f"internal error: {type(exc).__name__}: {exc} (please report it with the design)"}
    failed = len(result.failed)
    return {"status": "failed-nets" if failed else "ok", "nets": len(result.nets),
            "routed": len(result.nets) - failed, "failed": failed, "length_um": float(result.total_length),
            "vias": int(result.total_vias), "files": files, "time_s": t_load + time.perf_counter() - t0,
            "cpu_s": time.process_time() - c0, "worker": _worker_name()}


def _worker_name() -> str:
    """The Dask worker's address inside a Dask worker, else the process id."""
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return f"pid {os.getpid()}"


# --------------------------------------------------------------------------- running


def _mp_context():
    """forkserver where the platform has it (workers forked from a fresh single-threaded
    server), else spawn; never plain fork of a process that may hold Numba's threads."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["era_route.batch"])  # workers fork with era-route imported
    return ctx


_DIED = ("its worker process died while routing it (killed, out of memory, or a crash in "
         "compiled code)")


class _LocalRunner:
    """Tasks on `jobs` local processes: submit as the designs load, results as they finish."""

    def __init__(self, jobs: int) -> None:
        self.ctx = _mp_context()
        self.jobs = jobs
        self.pool = ProcessPoolExecutor(max_workers=jobs, mp_context=self.ctx)
        self.tasks: dict[int, tuple] = {}
        self.futures: dict[Any, int] = {}

    def submit(self, i: int, args: tuple) -> None:
        self.tasks[i] = args
        self.futures[self.pool.submit(route_one, *args)] = i

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)

    def results(self) -> Iterator[tuple[int, dict[str, Any]]]:
        suspects: list[int] = []
        pending = set(self.futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in sorted(done, key=self.futures.__getitem__):
                try:
                    yield self.futures[f], f.result()
                except BrokenProcessPool:  # some worker died: every unfinished future says so
                    suspects.append(self.futures[f])
        self.pool.shutdown(wait=True)
        # each suspect alone in a fresh process: only the one that kills its process crashes
        queue = sorted(suspects)
        running: dict[Any, tuple[int, ProcessPoolExecutor]] = {}
        try:
            while queue or running:
                while queue and len(running) < self.jobs:
                    i = queue.pop(0)
                    solo = ProcessPoolExecutor(max_workers=1, mp_context=self.ctx)
                    running[solo.submit(route_one, *self.tasks[i])] = (i, solo)
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for f in sorted(done, key=lambda f: running[f][0]):
                    i, solo = running.pop(f)
                    solo.shutdown(wait=True)
                    try:
                        yield i, f.result()
                    except BrokenProcessPool:
                        yield i, {"status": "crashed", "error": _DIED}
        finally:
            for _, solo in running.values():
                solo.shutdown(wait=False, cancel_futures=True)


class _DaskRunner:
    """Tasks on the Dask cluster at `scheduler`; the same interface as _LocalRunner."""

    def __init__(self, scheduler: str) -> None:
        try:
            from distributed import Client
        except ImportError as exc:  # pragma: no cover - distributed is a dependency
            raise BatchError(f"a Dask scheduler needs dask.distributed: pip install 'era-route[dask]' ({exc})") \
                from None
        try:
            self.client = Client(scheduler, set_as_default=False)
        except (OSError, ValueError, TypeError) as exc:  # refused, timed out, or not an address
            text = str(exc).splitlines()[0] if str(exc) else ""
            raise BatchError(f"cannot reach the Dask scheduler at {scheduler!r}: {type(exc).__name__}: {text}") \
                from None
        self.tag = os.urandom(6).hex()  # fresh keys: never an earlier batch's result
        self.futures: dict[Any, int] = {}

    def submit(self, i: int, args: tuple) -> None:
        f = self.client.submit(route_one, *args, pure=False, key=f"era-route-batch-{self.tag}-{i}")
        self.futures[f] = i

    def close(self) -> None:
        self.client.close()

    def results(self) -> Iterator[tuple[int, dict[str, Any]]]:
        from distributed import as_completed

        for f in as_completed(list(self.futures), loop=self.client.loop):
            i = self.futures[f]
            try:
                yield i, f.result()
            except Exception as exc:  # KilledWorker (the task killed its workers), or lost
                name = type(exc).__name__
                text = str(exc).splitlines()[0] if str(exc) else ""
                yield i, {"status": "crashed", "error": _DIED if name == "KilledWorker" else f"{name}: {text}"}


def _write_outputs(folder: Path, fp: str, res: dict[str, Any]) -> list[str]:
    """Write a task's files and then the fingerprint into `folder` (all atomically)."""
    folder.mkdir(parents=True, exist_ok=True)
    try:
        (folder / STAMP).unlink()  # stale until the new outputs are all there
    except FileNotFoundError:
        pass
    names = sorted(res["files"])
    for fname in names:
        atomic_write(folder / fname, res["files"][fname])
    stamp = {"fingerprint": fp, "era_route": er.__version__, "status": res["status"], "nets": res["nets"],
             "routed": res["routed"], "failed": res["failed"], "length_um": _round(res["length_um"]),
             "vias": res["vias"], "files": names}
    atomic_write(folder / STAMP, json.dumps(stamp, indent=2) + "\n")
    return names


def route_batch(designs: Iterable[str | os.PathLike[str]], out_dir: str | os.PathLike[str], *,
                jobs: int | None = None, scheduler: str | None = None, force: bool = False,
                options: BatchOptions | None = None,
                on_result: Callable[[DesignOutcome, int, int], None] | None = None) -> BatchResult:
    """Route every design of `designs` (files, folders, glob patterns: `expand_designs`) into
    `out_dir/<file stem>/` and write `out_dir/batch-summary.json` and `.csv`.

    jobs: local worker processes (default os.cpu_count()); scheduler: the address of a
    Dask scheduler ("tcp://host:8786") to route on instead (then `jobs` is unused).
    force: reroute designs whose outputs are up to date. on_result(outcome, done, total)
    is called in this process as each design finishes (skipped and refused ones first).
    Raises BatchError (nothing done) when the designs cannot be found.
    """
    t_start = time.perf_counter()
    options = options or BatchOptions()
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise ValueError(f"jobs must be a positive int, got {jobs!r}")
    jobs = jobs or os.cpu_count() or 1
    paths = expand_designs(designs)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise BatchError(f"{out}: exists and is not a directory")
    outcomes: list[DesignOutcome | None] = [None] * len(paths)
    total = len(paths)
    done = 0

    def finish(i: int, o: DesignOutcome) -> None:
        nonlocal done
        outcomes[i] = o
        done += 1
        if on_result is not None:
            on_result(o, done, total)

    # up to date? (cheap: no design is parsed for this)
    prints: dict[int, str | None] = {}
    todo: list[int] = []
    for i, p in enumerate(paths):
        try:
            raw = p.read_bytes()
        except OSError:
            raw = None  # load_design says why, in its words
        prints[i] = None if raw is None else fingerprint(raw, options, _referenced_files(p, raw))
        stamp = None if force or raw is None else _up_to_date(out / p.stem, prints[i])
        if stamp is None:
            todo.append(i)
            continue
        finish(i, DesignOutcome(str(p), p.stem, "skipped", nets=stamp["nets"], routed=stamp["routed"],
                                failed=stamp["failed"], length_um=stamp["length_um"], vias=stamp["vias"],
                                previous=stamp["status"], files=list(stamp["files"])))

    runner = None
    try:
        for i in todo:  # load here (errors exactly as `era-route DESIGN` gives them), route there
            p = paths[i]
            t0 = time.perf_counter()
            try:
                design = er.load_design(p)
                er.check_grid_size(design, options.max_nodes)
            except (er.DesignError, er.ResourceLimitError) as exc:
                finish(i, DesignOutcome(str(p), p.stem, "bad-input", error=str(exc)))
                continue
            except Exception as exc:  # a loader bug: this design only
                finish(i, DesignOutcome(str(p), p.stem, "crashed",
                                        error=f"internal error while loading: {type(exc).__name__}: {exc}"))
                continue
            if prints[i] is None:  # unreadable a moment ago, yet it loaded
                raw = p.read_bytes()
                prints[i] = fingerprint(raw, options, _referenced_files(p, raw))
            if runner is None:
                runner = _DaskRunner(scheduler) if scheduler else _LocalRunner(max(1, min(jobs, len(todo))))
            runner.submit(i, (design, options, time.perf_counter() - t0))
        for i, res in runner.results() if runner is not None else ():
            p = paths[i]
            o = DesignOutcome(str(p), p.stem, res["status"], time_s=float(res.get("time_s", 0.0)),
                              cpu_s=float(res.get("cpu_s", 0.0)), worker=res.get("worker", ""),
                              error=res.get("error"))
            if o.status in ("ok", "failed-nets"):
                o.nets, o.routed, o.failed = res["nets"], res["routed"], res["failed"]
                o.length_um, o.vias = _round(res["length_um"]), res["vias"]
                try:
                    o.files = _write_outputs(out / p.stem, prints[i], res)
                except OSError as exc:
                    o.status, o.files = "bad-input", []
                    o.error = f"cannot write into {out / p.stem}: {exc.strerror or exc}"
            finish(i, o)
    finally:
        if runner is not None:
            runner.close()

    result = BatchResult([o for o in outcomes if o is not None], out, options,
                         wall_s=time.perf_counter() - t_start)
    write_summary(result)
    return result


def write_summary(result: BatchResult) -> tuple[Path, Path]:
    """batch-summary.json (deterministic) and batch-summary.csv (with times), atomically."""
    result.out_dir.mkdir(parents=True, exist_ok=True)
    js = atomic_write(result.out_dir / SUMMARY_JSON, json.dumps(result.summary(), indent=2) + "\n")
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_FIELDS)
    for o in result.outcomes:
        w.writerow([o.name, o.design, o.status, o.nets, o.routed, o.failed, f"{o.length_um:.6f}", o.vias,
                    f"{o.time_s:.3f}", f"{o.cpu_s:.3f}", o.error or ""])
    cs = atomic_write(result.out_dir / SUMMARY_CSV, buf.getvalue())
    return js, cs
