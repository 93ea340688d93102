"""The ``vbi-study`` command line."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from .. import __version__


def _fail(message: str, code: int = 2):
    click.echo(f"vbi-study: error: {message}", err=True)
    sys.exit(code)


def _load(path):
    from .study import StudyError, load_study

    try:
        return load_study(path)
    except StudyError as exc:
        _fail(str(exc))


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="vbi-study")
def main():
    """Railway vehicle-bridge interaction studies (Lou & Zeng 2007 and beyond)."""


@main.command()
@click.argument("study", type=click.Path(dir_okay=False))
@click.option("--out", default="results", show_default=True, type=click.Path(file_okay=False),
              help="Folder that receives <out>/<name>/.")
@click.option("--jobs", "-j", default=-1, show_default=True, help="Worker processes (-1: all cores).")
@click.option("--backend", type=click.Choice(["loky", "dask"]), default="loky", show_default=True,
              help="loky: worker processes on this machine; dask: the workers of a Dask cluster "
                   "(--scheduler, or a local cluster of --jobs processes).")
@click.option("--scheduler", default=None,
              help="Dask scheduler address (with --backend dask); unreachable after 10 s is an error.")
@click.option("--dask-timeout", type=float, default=20.0, show_default=True,
              help="Seconds to wait for a first Dask worker, or for one after all were lost.")
@click.option("--force", is_flag=True,
              help="Compute the study's runs again (rows of other versions of the study are kept).")
@click.option("--wait", "wait_lock", is_flag=True,
              help="Wait for another run writing the same store instead of refusing.")
@click.option("--repair", is_flag=True,
              help="Set damaged parts of the store aside (damaged/) and compute their runs again.")
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
@click.option("--batch-size", type=int, default=None, help="Runs per task (default: automatic).")
def run(study, out, jobs, backend, scheduler, dask_timeout, force, wait_lock, repair, quiet, batch_size):
    """Run STUDY.yaml and store its results in Parquet.

    One run writes a store at a time (a second refuses, naming the first one's PID); Ctrl-C or
    SIGTERM stops within a second or two with every finished run stored (exit 130); a damaged
    store is refused until --repair."""
    from .runner import RunError, prestart, run_study
    from .store import StoreError

    if backend == "loky":
        prestart()  # the worker starts while the study is read and checked
    s = _load(study)
    try:
        res = run_study(s, out=out, jobs=jobs, backend=backend, scheduler=scheduler, force=force,
                        progress=not quiet, batch_size=batch_size, wait=wait_lock, repair=repair,
                        dask_timeout=dask_timeout)
    except (StoreError, RunError) as exc:
        _fail(str(exc), 1)
    except ValueError as exc:
        _fail(str(exc))
    except OSError as exc:
        _fail(f"{exc.filename or out}: {exc.strerror or exc}", 1)
    dest = Path(out) / s.name
    click.echo(f"{s.name}: {res.ok} ok, {res.failed} failed, {res.skipped} already stored "
               f"({res.total} runs) in {res.wall_s:.2f} s -> {dest}", err=True)
    for e in res.errors:
        click.echo(f"  failed {e}", err=True)
    if res.interrupted:
        click.echo("interrupted: finished runs are stored; run again to resume", err=True)
        sys.exit(130)
    if s.reference and res.ok:
        from .tables import build_table, load_summary, read_reference, render

        ref = read_reference(s.reference["table"])
        by = s.reference.get("by") or s.grid_keys()[0].replace(".", "_")
        try:
            click.echo(render(build_table(load_summary(dest), by, reference=ref), "text", by))
        except ValueError:
            pass
    sys.exit(1 if res.failed else 0)


@main.command()
@click.argument("study", type=click.Path(dir_okay=False))
@click.option("--limit", default=50, show_default=True, help="Rows to show (0: all).")
def expand(study, limit):
    """List the runs of STUDY.yaml without running them."""
    s = _load(study)
    keys = s.grid_keys()
    click.echo(f"{s.n_runs} runs")
    head = ["run_id"] + [k for k in keys]
    rows = []
    for i, (rid, gv, _) in enumerate(s.cases()):
        if limit and i >= limit:
            break
        rows.append([rid] + [str(gv.get(k)) for k in keys])
    widths = [max(len(r[i]) for r in [head] + rows) for i in range(len(head))]
    click.echo("  ".join(h.ljust(w) for h, w in zip(head, widths)))
    for r in rows:
        click.echo("  ".join(c.ljust(w) for c, w in zip(r, widths)))
    if limit and s.n_runs > limit:
        click.echo(f"... {s.n_runs - limit} more")


def _where(pairs):
    out = {}
    for p in pairs:
        if "=" not in p:
            _fail(f"--where expects KEY=VALUE, got {p!r}")
        k, v = p.split("=", 1)
        out[k] = v
    return out


@main.command()
@click.argument("result", type=click.Path(file_okay=False))
@click.option("--by", required=True, help="Column whose values become the table's columns.")
@click.option("--format", "fmt", type=click.Choice(["text", "markdown", "csv", "latex"]), default="text")
@click.option("--reference", default=None, help="Reference table (paper-table1, paper-table2 or a CSV).")
@click.option("--where", multiple=True, help="KEY=VALUE filter on the summary (repeatable).")
@click.option("--metrics", default=None, help="Comma-separated metrics (default: the paper's seven).")
@click.option("--percentiles", default="5,50,95", show_default=True,
              help="Percentiles across seeds for Monte-Carlo studies.")
def table(result, by, fmt, reference, where, metrics, percentiles):
    """Print a paper-style table of a stored study RESULT (results/<name>)."""
    from .store import Store
    from .tables import build_table, load_summary, read_reference, render

    try:
        df = load_summary(result, _where(where))
        if reference is None:
            ref_spec = (Store(Path(result)).read_manifest().get("reference") or {})
            reference = ref_spec.get("table")
        ref = read_reference(reference) if reference else None
        from ..response import ALL_METRICS, METRICS

        mlist = tuple(metrics.split(",")) if metrics else METRICS
        unknown = [m for m in mlist if m not in ALL_METRICS]
        if unknown:
            _fail(f"--metrics: unknown metric {unknown[0]!r}; choose from {', '.join(ALL_METRICS)}")
        pct = tuple(float(p) for p in percentiles.split(",") if p.strip())
        click.echo(render(build_table(df, by, mlist, reference=ref, percentiles=pct), fmt, by), nl=False)
    except ValueError as exc:
        _fail(str(exc))


@main.command()
@click.argument("result", type=click.Path(file_okay=False))
@click.option("--run", "run_id", default=None, help="run_id whose histories to draw (default: first).")
@click.option("--channels", default="bridge_mid_disp,bridge_mid_acc,car_disp,car_acc",
              show_default=True, help="Comma-separated history channels.")
@click.option("--x", "x", default=None, help="Draw metric-vs-parameter curves against this column.")
@click.option("--y", "y", default=None, help="Comma-separated metrics for --x curves.")
@click.option("--hue", default=None, help="Column giving one curve per value (with --x).")
@click.option("--envelope", is_flag=True, help="Metric envelopes against speed with limits and resonances.")
@click.option("--output", "-o", default=None, type=click.Path(dir_okay=False), help="PNG file.")
def plot(result, run_id, channels, x, y, hue, envelope, output):
    """Draw time histories (paper Figs. 3-6) or metric curves from stored results (PNG)."""
    from . import plots

    try:
        if envelope:
            path = plots.envelopes(result, (y or plots.ENVELOPE_METRICS_TEXT).split(","), output)
        elif x:
            path = plots.metric_curves(result, x, (y or "bridge_mid_disp_max").split(","), hue, output)
        else:
            path = plots.histories(result, run_id, channels.split(","), output)
    except ValueError as exc:
        _fail(str(exc))
    click.echo(str(path))


@main.command()
@click.argument("result", type=click.Path(file_okay=False))
@click.option("--format", "fmt", type=click.Choice(["markdown", "csv"]), default="markdown")
@click.option("--where", multiple=True, help="KEY=VALUE filter on the summary (repeatable).")
def check(result, fmt, where):
    """Design-check summary of a stored speed sweep: envelope over speed against EN 1991-2 limits.

    Deck acceleration against 3.5 m/s2 (ballasted) or 5 m/s2 (direct fastened, bridge.track),
    car-body acceleration against the comfort levels, dynamic amplification, predicted
    resonance speeds v = n0 d / i.  Check the figures against the standard before design use."""
    from .store import Store
    from .sweeps import design_check, render_check
    from .tables import load_summary

    try:
        df = load_summary(result, _where(where))
        manifest = Store(Path(result)).read_manifest()
        click.echo(render_check(design_check(df, manifest, manifest.get("base_case", {})), fmt), nl=False)
    except ValueError as exc:
        _fail(str(exc))


@main.command()
@click.option("--pipeline", "pipeline_file", default="pipeline/paper.yaml", show_default=True,
              type=click.Path(dir_okay=False), help="Declared steps to run.")
@click.option("--out", default="results", show_default=True, type=click.Path(file_okay=False))
@click.option("--jobs", "-j", default=-1, show_default=True)
def reproduce(pipeline_file, out, jobs):
    """Regenerate results/ (tables, figures, comparison report) from studies/."""
    from .reproduce import reproduce as run_pipeline

    try:
        for line in run_pipeline(pipeline_file, out, jobs=jobs):
            click.echo(line, err=True)
    except ValueError as exc:
        _fail(str(exc))


@main.command()
@click.option("--quick", is_flag=True, help="Smaller workloads (a smoke run).")
@click.option("--output", "-o", default="results/benchmarks.md", show_default=True)
def bench(quick, output):
    """Throughput benchmark: fast path vs the full-assembly baseline."""
    from .bench import run_benchmarks

    text = run_benchmarks(quick=quick, output=output)
    click.echo(text)


if __name__ == "__main__":  # pragma: no cover
    main()
