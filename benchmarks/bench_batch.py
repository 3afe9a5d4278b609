"""Batch benchmark: wall time of `route_batch` over 8 designs, local processes and Dask.

    python benchmarks/bench_batch.py [--designs 8] [--size 1000] [--repeats 3] [--out docs/bench/batch_table.md]

The designs are the router benchmark's `scale` family (benchmarks/bench_route.py) at
N x N nodes, two layers, each with its own seed, written as JSON files. In one run:

* `in-process`: `era_route.route` + `write_all` for each design in a loop in this process
  (no pool; kernels already loaded): the work itself.
* `--jobs 1`, `--jobs 2`: `route_batch(..., jobs=J, force=True)` on local processes (a fresh
  pool per batch: worker start-up and kernel loading are included).
* `dask`: a `distributed.LocalCluster` (2 worker processes x 1 thread, 127.0.0.1, no
  dashboard) started here, then `route_batch(..., scheduler=address, force=True)`; the
  first batch meets freshly started workers (cold), later ones reuse them (warm). The
  cluster's start-up is timed on its own.

Every configuration runs `--repeats` times, interleaved (median and min reported), and writes
the same outputs (checked: every file but timings.json byte-identical to the in-process run).
Speed-up = wall(--jobs 1) / wall(--jobs 2); Dask overhead = wall(dask) / wall(--jobs 2) - 1.
Each design's CPU time in its worker (`DesignOutcome.cpu_s`, route + render, the first design
of a worker including the kernels' loading) is summed per worker: the busiest worker's CPU
time is what the batch's wall time would be on otherwise idle cores (less the start of the
processes), a figure that other jobs on a shared machine do not inflate.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
for p in (str(REPO), str(HERE)):
    if p not in sys.path:
        sys.path.insert(0, p)

import era_route as er  # noqa: E402
from bench_route import SEED, _fmt_table, make_scale  # noqa: E402
from era_route.batch import STAMP, route_batch  # noqa: E402


def _outputs(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())
            if p.is_file() and not p.name.endswith(".timings.json") and p.name != STAMP}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--designs", type=int, default=8)
    ap.add_argument("--size", type=int, default=1000, help="die side in nodes (scale family)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "bench" / "batch_table.md")
    args = ap.parse_args(argv)

    t_all = time.perf_counter()
    tmp = Path(tempfile.mkdtemp(prefix="bench-batch-"))
    folder = tmp / "designs"
    folder.mkdir()
    for k in range(args.designs):
        data = make_scale(args.size, seed=SEED + k)
        data["name"] = f"d{k}"
        (folder / f"d{k}.json").write_text(json.dumps(data))
    files = sorted(folder.glob("*.json"))
    nets = sum(len(er.load_design(f).nets) for f in files)
    print(f"{len(files)} designs of {args.size} x {args.size} x 2 nodes, {nets} nets in all", flush=True)

    er.warmup()
    walls: dict[str, list[float]] = {}
    cpus: dict[str, list[tuple[float, float]]] = {}  # (sum of the designs' CPU s, busiest worker's CPU s)
    reference: dict[str, dict[str, bytes]] = {}
    load0 = os.getloadavg()

    def check(out: Path) -> None:
        for f in files:
            assert _outputs(out / f.stem) == reference[f.stem], f"{out / f.stem} differs from the in-process run"

    # the reference outputs: the work alone, in this process
    t0 = time.perf_counter()
    for f in files:
        er.write_all(er.route(er.load_design(f)), tmp / "inproc" / f.stem)
    walls["in-process (no pool)"] = [time.perf_counter() - t0]
    reference = {f.stem: _outputs(tmp / "inproc" / f.stem) for f in files}
    print(f"  in-process   {walls['in-process (no pool)'][-1]:.2f} s", flush=True)

    cluster = None
    cluster_start = None
    if not args.no_dask:
        from distributed import LocalCluster

        t0 = time.perf_counter()
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None, silence_logs=40)
        cluster_start = time.perf_counter() - t0
    try:
        # the configurations interleaved, repetition by repetition, so that other jobs on the
        # machine slow them alike
        for r in range(args.repeats):
            configs = [("in-process (no pool)", None, None)] if r > 0 else []
            configs += [("--jobs 1", 1, None), ("--jobs 2", 2, None)]
            if cluster is not None:
                configs.append(("dask, cold workers" if r == 0 else "dask, warm workers", None,
                                cluster.scheduler_address))
            for key, jobs, scheduler in configs:
                out = tmp / key.split(",")[0].replace(" ", "").replace("-", "")
                t0 = time.perf_counter()
                if jobs is None and scheduler is None:
                    for f in files:
                        er.write_all(er.route(er.load_design(f)), out / f.stem)
                else:
                    res = route_batch([folder], out, jobs=jobs, scheduler=scheduler, force=True)
                    assert res.exit_code == 0, [(o.name, o.status, o.error) for o in res.outcomes]
                    per_worker: dict[str, float] = {}
                    for o in res.outcomes:
                        per_worker[o.worker] = per_worker.get(o.worker, 0.0) + o.cpu_s
                    cpus.setdefault(key, []).append((sum(per_worker.values()), max(per_worker.values())))
                walls.setdefault(key, []).append(time.perf_counter() - t0)
                check(out)
                print(f"  {key:<20} {walls[key][-1]:.2f} s   (load average {os.getloadavg()[0]:.1f})", flush=True)
    finally:
        if cluster is not None:
            cluster.close()
    total = time.perf_counter() - t_all

    j1 = statistics.median(walls["--jobs 1"])
    j2 = statistics.median(walls["--jobs 2"])
    rows = []
    for key, ws in walls.items():
        med = statistics.median(ws)
        c = cpus.get(key)
        rows.append([key, str(len(ws)), f"{med:.2f}", f"{min(ws):.2f}", f"{j1 / med:.2f}",
                     f"{(med / j2 - 1) * 100:+.0f}%",
                     f"{statistics.median(x[0] for x in c):.2f}" if c else "-",
                     f"{statistics.median(x[1] for x in c):.2f}" if c else "-"])
    plain, md_table = _fmt_table(["configuration", "runs", "median wall s", "min wall s",
                                  "speed-up vs --jobs 1", "vs --jobs 2", "designs' CPU s",
                                  "busiest worker CPU s"], rows)
    c1 = statistics.median(x[1] for x in cpus["--jobs 1"])
    c2 = statistics.median(x[1] for x in cpus["--jobs 2"])
    summary = [f"--jobs 2 over --jobs 1: {j1 / j2:.2f}x wall (medians; min-of-runs "
               f"{min(walls['--jobs 1']) / min(walls['--jobs 2']):.2f}x) on {os.cpu_count()} cores",
               f"--jobs 2 over --jobs 1 in CPU time, the busiest worker's (what the wall time would be with "
               f"the cores to ourselves, less process start-up): {c1:.2f} s / {c2:.2f} s = {c1 / c2:.2f}x",
               f"pool overhead at --jobs 1 over the in-process loop: "
               f"{j1 - statistics.median(walls['in-process (no pool)']):+.2f} s"]
    if cluster_start is not None:
        j2min = min(walls["--jobs 2"])
        cold = statistics.median(walls["dask, cold workers"])
        summary.append(f"Dask LocalCluster (2 workers x 1 thread) against --jobs 2: cold workers "
                       f"{(cold / j2 - 1) * 100:+.0f}% ({cold - j2:+.2f} s) against the median, "
                       f"{(cold / j2min - 1) * 100:+.0f}% ({cold - j2min:+.2f} s) against the fastest run")
        if "dask, warm workers" in walls:
            warm = statistics.median(walls["dask, warm workers"])
            wmin = min(walls["dask, warm workers"])
            summary.append(f"Dask, warm workers (a long-lived cluster): {(warm / j2 - 1) * 100:+.0f}% "
                           f"({warm - j2:+.2f} s) medians, {(wmin / j2min - 1) * 100:+.0f}% "
                           f"({wmin - j2min:+.2f} s) fastest runs")
        summary.append(f"LocalCluster start-up (not in the walls above): {cluster_start:.2f} s")

    now = _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    cmd = "python benchmarks/bench_batch.py " + " ".join(argv if argv is not None else sys.argv[1:])
    import numba
    load = os.getloadavg()
    machine = (f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
               f"numba {numba.__version__}, {platform.system()} {platform.release()}; 1-min load average "
               f"{load0[0]:.2f} at the start, {load[0]:.2f} at the end (other jobs running: above 1 means "
               "the two cores were shared)")
    print(f"\ncommand: {cmd}\nmachine: {machine}\ndate: {now}\ntotal wall time: {total:.0f} s\n")
    print(plain)
    print("\n".join(summary))
    md = ["# Batch benchmark (`benchmarks/bench_batch.py`)", "",
          f"* command: `{cmd.strip()}`", f"* machine: {machine}",
          f"* date: {now}; total wall time {total:.0f} s",
          f"* designs: {len(files)} x the `scale` family at {args.size} x {args.size} x 2 nodes (seeds "
          f"{SEED}..{SEED + len(files) - 1}), {nets} nets in all; every output format; outputs of every "
          "configuration checked byte-identical (timings.json aside) to the in-process run", "",
          "Wall time of one whole batch (`route_batch`, force=True), including worker start-up and kernel "
          "loading for the local pools (a fresh pool per batch).", "",
          md_table, "", *[f"* {s}" for s in summary], ""]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(md) + "\n", encoding="utf-8")
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
