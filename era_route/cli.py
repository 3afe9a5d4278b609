"""The command line: `era-route DESIGN.json`. A thin layer over the public API."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Optional

import typer

EXIT_OK, EXIT_FAILED_NETS, EXIT_BAD_INPUT = 0, 1, 2

app = typer.Typer(add_completion=False, no_args_is_help=True, rich_markup_mode=None,
                  help="Route a design with ERA* and write GDS, DEF/LEF, a report and a picture.")


def _fail(message: str, code: int = EXIT_BAD_INPUT) -> None:
    typer.echo(f"era-route: error: {message}", err=True)
    raise typer.Exit(code)


@app.command()
def main_command(
    design: Path = typer.Argument(..., help="Design file (JSON, format v1: see docs/design-format.md)."),
    out: Optional[Path] = typer.Option(None, "-o", "--out", help="Output directory [default: ./<name>_routed/]."),
    algorithm: str = typer.Option("era", "--algorithm", "-a", help="Search kernel: era, astar or ra."),
    order: str = typer.Option("hpwl", "--order",
                              help="Net order: hpwl (short first), -hpwl, name, file, pins."),
    formats: str = typer.Option("gds,def,json,svg", "--formats", help="Comma-separated: gds, def, json, svg."),
    check: bool = typer.Option(False, "--check", help="Verify the written GDS with the independent checker."),
    quiet: bool = typer.Option(False, "-q", "--quiet", help="No progress bar and no table."),
) -> None:
    """Route DESIGN and write the results into the output directory."""
    import time

    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from . import DesignError, load_design, route
    from .outputs import FORMATS, print_summary, write_all
    from .router import ORDERS
    from .search import ALGORITHMS

    if algorithm not in ALGORITHMS:
        _fail(f"--algorithm must be one of {', '.join(sorted(ALGORITHMS))}, got {algorithm!r}")
    if order not in ORDERS:
        _fail(f"--order must be one of {', '.join(ORDERS)}, got {order!r}")
    wanted = [f.strip() for f in formats.split(",") if f.strip()]
    bad = [f for f in wanted if f not in FORMATS]
    if bad or not wanted:
        _fail(f"--formats takes a comma-separated list of {', '.join(FORMATS)}, got {formats!r}")

    t0 = time.perf_counter()
    try:
        model = load_design(design)
    except DesignError as exc:
        _fail(f"{design}: {exc}")
    except OSError as exc:
        _fail(f"{design}: {exc.strerror or exc}")
    t_load = time.perf_counter() - t0

    err = Console(stderr=True)
    out_dir = out if out is not None else Path.cwd() / f"{model.name}_routed"
    if out_dir.exists() and not out_dir.is_dir():
        _fail(f"-o {out_dir}: exists and is not a directory")

    progress = Progress(TextColumn("routing"), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[net]}"),
                        TimeElapsedColumn(), console=err, disable=quiet or not err.is_terminal, transient=True)
    with progress:
        task = progress.add_task("route", total=len(model.nets), net="")

        def tick(done: int, total: int, net) -> None:
            progress.update(task, completed=done, net=net.name)

        result = route(model, algorithm=algorithm, order=order, progress=tick)
    result.timings = {"load": t_load, **result.timings}

    t1 = time.perf_counter()
    try:
        written = write_all(result, out_dir, [f for f in wanted if f != "json"])
        result.timings["write"] = time.perf_counter() - t1
        if "json" in wanted:
            written.update(write_all(result, out_dir, ["json"]))
    except OSError as exc:
        _fail(f"cannot write into {out_dir}: {exc.strerror or exc}")

    if not quiet:
        print_summary(result, Console())
        for fmt, path in written.items():
            typer.echo(f"wrote {path}")

    failed = len(result.failed)
    if check:
        if "gds" not in written:
            _fail("--check needs the gds format")
        from .check import check_gds

        report = check_gds(model, written["gds"], failed_nets=[n.name for n in result.failed])
        typer.echo(report.summary())
        if not report.ok:
            raise typer.Exit(EXIT_FAILED_NETS)
    if failed:
        if quiet:
            typer.echo(f"era-route: {failed} of {len(result.nets)} nets failed", err=True)
        raise typer.Exit(EXIT_FAILED_NETS)


def main() -> None:
    """Console-script entry point."""
    try:
        app(prog_name="era-route")
    except KeyboardInterrupt:
        typer.echo("era-route: interrupted", err=True)
        sys.exit(130)


if __name__ == "__main__":
    main()
