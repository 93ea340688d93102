"""Execute a study: joblib fan-out (local processes or a Dask cluster), streamed to Parquet.

Runs are grouped into batches so thousands of small crossings are not dominated by dispatch;
finished batches stream back as they complete and each is written as a new Parquet part at
once, so Ctrl-C, SIGTERM or a kill loses only the runs in flight.  A run that raises is recorded with ``status = "failed"`` and its error; the others
finish.  Re-running a study skips the runs already stored with status ok.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..response import ALL_METRICS, METRICS, run_flags
from .store import Store, provenance



def flatten(case: dict, prefix: str = "") -> dict:
    """Scalar leaves of a case as ``a_b_c`` columns; lists become JSON text."""
    out = {}
    for k, v in case.items():
        name = f"{prefix}_{k}" if prefix else k
        if isinstance(v, dict):
            out.update(flatten(v, name))
        elif isinstance(v, list):
            out[name] = json.dumps(v, sort_keys=True)
        else:
            out[name] = v
    return out


def column_name(key: str) -> str:
    return key.replace(".", "_")


def _simulate_case(case: dict):
    from .build import build_models
    from ..simulation import simulate

    return simulate(**build_models(case))


def run_one(run_id: str, case: dict, histories: bool):
    """Run one case; never raises.  Returns (metrics row, histories table or None)."""
    row = {"run_id": run_id}
    t0 = time.perf_counter()
    hist = None
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            resp = _simulate_case(case)
            peaks = resp.peaks()
        row.update(peaks)
        row.update(run_flags(peaks))
        row["status"] = "ok"
        row["error"] = ""
        row["warnings"] = "; ".join(dict.fromkeys(f"{w.category.__name__}: {w.message}" for w in caught))
        row["n_steps"] = len(resp.t) - 1
        if histories:
            import pyarrow as pa

            h = resp.histories()
            cols = {"run_id": pa.array([run_id] * len(resp.t))}
            cols.update({k: pa.array(np.asarray(v, dtype=float)) for k, v in h.items()})
            hist = pa.table(cols)
    except Exception as exc:  # recorded, the study goes on
        row.update({m: math.nan for m in ALL_METRICS})
        row.update(contact_loss=False)
        row["status"] = "failed"
        row["error"] = f"{type(exc).__name__}: {exc}".splitlines()[0]
        row["warnings"] = ""
        row["n_steps"] = 0
    row["elapsed_s"] = time.perf_counter() - t0
    return row, hist


def _failed(run_id, exc):
    row = {"run_id": run_id, **{m: math.nan for m in ALL_METRICS}, "contact_loss": False, "status": "failed",
           "error": f"{type(exc).__name__}: {exc}".splitlines()[0], "warnings": "", "n_steps": 0,
           "elapsed_s": 0.0}
    return row, None


def _batch_key(case):
    """Runs that share vehicle, gravity and integrator (all but dt) go through one kernel call."""
    s = dict(case["solver"])
    s.pop("dt")
    return json.dumps([case["vehicle"], case["gravity"], s], sort_keys=True)


def run_peaks_batch(items):
    """Peaks of many smooth, cosine-dip or random-track runs through
    :func:`vbi_study.batch.crossing_peaks`."""
    from ..batch import crossing_peaks
    from ..simulation import (ModelValidityWarning, ResolutionWarning, _check_resolution, plan_run,
                              warn_contact_loss)
    from .build import build_bridge, build_irregularity, build_models

    out = []
    groups: dict[str, list] = {}
    for rid, case in items:
        groups.setdefault(_batch_key(case), []).append((rid, case))
    bridges: dict = {}
    for members in groups.values():
        t0 = time.perf_counter()
        try:
            first = build_models(members[0][1])
        except Exception as exc:  # the whole group shares the failing vehicle or solver
            out.extend(_failed(rid, exc) for rid, _ in members)
            continue
        vehicle, solver, gravity = first["vehicle"], first["solver"], first["gravity"]
        runs, ok, plans = [], [], []
        for rid, case in members:
            try:
                key = json.dumps(case["bridge"], sort_keys=True)
                bridge = bridges.get(key) or bridges.setdefault(key, build_bridge(case["bridge"]))
                irr = build_irregularity(case["irregularity"])
                speed, acc, dt = float(case["speed"]), float(case["acceleration"]), float(case["solver"]["dt"])
                if not (speed > 0 and math.isfinite(speed)):
                    raise ValueError(f"speed must be positive, got {speed!r}")
                if not (dt > 0 and math.isfinite(dt)):
                    raise ValueError(f"solver.dt must be positive, got {dt!r}")
                s = solver if dt == solver.dt else type(solver)(**{**solver.__dict__, "dt": dt})
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always", ResolutionWarning)
                    _check_resolution(bridge, s, speed, irr)
                plan = plan_run(vehicle, bridge, speed, acc, irr, s, gravity, case.get("approach"))
                runs.append((bridge, speed, acc, irr, dt, case.get("approach")))
                plans.append(plan)
                ok.append((rid, [f"{w.category.__name__}: {w.message}" for w in caught]))
            except Exception as exc:
                out.append(_failed(rid, exc))
        if not runs:
            continue
        try:
            peaks = crossing_peaks(vehicle, runs, solver, gravity, extended=True, plans=plans)
        except Exception as exc:  # recorded, the other groups go on
            out.extend(_failed(rid, exc) for rid, _ in ok)
            continue
        each = (time.perf_counter() - t0) / len(runs)
        for (rid, warn), p, plan in zip(ok, peaks, plans):
            values = dict(zip(ALL_METRICS, map(float, p)))
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", ModelValidityWarning)
                warn_contact_loss(values["contact_force_min"])
            warn = "; ".join(dict.fromkeys(warn + [f"{w.category.__name__}: {w.message}" for w in caught]))
            row = {"run_id": rid, **values, **run_flags(values), "status": "ok", "error": "",
                   "warnings": warn, "n_steps": int(plan.timing.nsteps), "elapsed_s": each}
            out.append((row, None))
    return out


#: surfaces whose peak-only runs take the batch kernel (:func:`vbi_study.batch.supports`)
FAST_KINDS = ("smooth", "cosine-dip", "random")


def run_batch(items, histories: bool):
    """Worker entry point: a list of (run_id, case, grid columns) -> list of (row, histories).

    Runs without histories on a smooth, cosine-dip or random surface take the batch kernel; the
    rest (histories, sampled profiles) run one by one through ``simulate``.  Each row
    carries the flattened case and the grid columns."""
    fast, slow = [], []
    meta = {}
    for rid, case, gcols in items:
        meta[rid] = {**flatten(case), **gcols}
        kind = case["irregularity"]["kind"]
        (fast if not histories and kind in FAST_KINDS else slow).append((rid, case))
    out = run_peaks_batch(fast) if fast else []
    out.extend(run_one(rid, case, histories) for rid, case in slow)
    for row, _ in out:
        row.update(meta[row["run_id"]])
    return out


#: columns stored as integers; every other number is stored as float64 so parts agree
INT_COLUMNS = {"solver_modes", "n_steps", "irregularity_seed", "irregularity_class",
               "irregularity_components", "seeds"}


def _typed(row: dict) -> dict:
    for k, v in row.items():
        if isinstance(v, bool) or v is None:
            continue
        if isinstance(v, (int, float, np.integer, np.floating)):
            row[k] = int(v) if k in INT_COLUMNS else float(v)
    return row


@dataclass
class Outcome:
    total: int
    skipped: int
    ok: int = 0
    failed: int = 0
    interrupted: bool = False
    wall_s: float = 0.0
    errors: list = field(default_factory=list)


def _progress(total, enabled):
    from tqdm import tqdm

    return tqdm(total=total, disable=not enabled or not total, file=sys.stderr, unit="run", mininterval=0.5,
                dynamic_ncols=True, smoothing=0.1)


class _Interrupts:
    """SIGINT and SIGTERM become KeyboardInterrupt, but never inside a write: a signal that
    arrives while a part is being written is held until the write is complete (so no finished
    run is written twice or lost).  Only installed in the main thread."""

    def __init__(self):
        self.pending = False
        self.critical = False
        self.previous = {}

    def _handler(self, signum, frame):
        if self.critical:
            self.pending = True
        else:
            raise KeyboardInterrupt

    def __enter__(self):
        import signal
        import threading

        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self.previous[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc):
        import signal

        for sig, handler in self.previous.items():
            signal.signal(sig, handler)
        return False

    def write(self, fn):
        """Run ``fn`` with signals held; raise the held one afterwards."""
        self.critical = True
        try:
            fn()
        finally:
            self.critical = False
        if self.pending:
            self.pending = False
            raise KeyboardInterrupt


def run_study(study, out="results", jobs: int = -1, backend: str = "loky",
              scheduler: str | None = None, force: bool = False, progress: bool = True,
              batch_size: int | None = None, cases=None) -> Outcome:
    """Run every pending run of ``study`` and stream the results into ``out/<name>/``.

    ``cases`` (a callable returning (run_id, grid values, case) tuples) replaces the study's
    grid; it is how the refinement around resonance peaks adds its runs."""
    cases_fn = cases or study.cases
    from joblib import Parallel, delayed, parallel_config

    t_start = time.perf_counter()
    out = Path(out)
    root = (out / study.name).resolve()
    if out.resolve() not in root.parents:
        raise ValueError(f"study name {study.name!r} would write outside {out}")
    store = Store(root)
    if force and cases is None:
        store.clear()
    else:
        store.drop_not_ok()
    done = store.finished_ids()

    grid_cols = [column_name(k) for k in study.grid_keys()]
    # one pass over the run ids: duplicates and stored runs drop out; the column set is the
    # union over the (shared, memoised) case sections, so every part has the same schema
    seen, flat_seen, columns = set(), set(), set(grid_cols)
    n_pending = 0
    for rid, gv, case in cases_fn():
        if rid in seen:
            continue
        seen.add(rid)
        for k, v in case.items():
            if isinstance(v, dict):
                if id(v) not in flat_seen:
                    flat_seen.add(id(v))
                    columns.update(flatten(v, k))
            else:
                columns.add(k)
        n_pending += rid not in done
    columns = sorted(columns)
    outcome = Outcome(total=len(seen), skipped=len(seen) - n_pending)

    meta = provenance(study)
    current = set(seen)
    if cases is not None:  # runs added to the study (refinement) keep the earlier ones current
        current |= set(store.read_manifest().get("run_ids", []))
    manifest = dict(meta, status="running", out=str(root), grid_columns=grid_cols,
                    metrics=list(ALL_METRICS), run_ids=sorted(current))
    store.write_manifest(manifest)

    ncpu = os.cpu_count() or 1
    n_jobs = ncpu if jobs in (None, -1, 0) else max(1, int(jobs))
    if batch_size is None:
        batch_size = max(1, min(2000, math.ceil(n_pending / (4 * n_jobs)))) if n_pending else 1
    n_jobs = max(1, min(n_jobs, math.ceil(n_pending / batch_size) if n_pending else 1))
    if backend == "loky" and n_pending <= 16:
        n_jobs = 1  # a handful of crossings run faster here than a worker pool starts

    def batches():
        """Stream batches of pending runs (memory stays flat however large the grid)."""
        emitted, batch = set(), []
        for rid, gv, case in cases_fn():
            if rid in done or rid in emitted:
                continue
            emitted.add(rid)
            batch.append((rid, case, {column_name(k): v for k, v in gv.items()}))
            if len(batch) == batch_size:
                yield batch
                batch = []
        if batch:
            yield batch

    rows, hists = [], []
    signals = _Interrupts()

    def write_pending():
        nonlocal rows, hists
        if rows:
            store.write_summary([_typed({c: r.get(c) for c in columns} | r) for r in rows], meta)
        if hists:
            store.write_histories(hists, meta)
        rows, hists = [], []


    bar = _progress(n_pending, progress)
    client = None
    signals.__enter__()
    try:
        if backend == "dask":
            from distributed import Client

            client = Client(scheduler) if scheduler else Client(processes=False)
            config = dict(backend="dask")
            return_as = "generator"
        elif backend == "loky":
            config = dict(backend="loky" if n_jobs > 1 else "sequential")
            return_as = "generator_unordered"
        else:
            raise ValueError(f"unknown backend {backend!r} (loky or dask)")
        with parallel_config(**config):
            results = Parallel(n_jobs=n_jobs if backend != "dask" else -1, return_as=return_as,
                               batch_size=1, pre_dispatch="2*n_jobs")(
                delayed(run_batch)(b, study.histories) for b in batches())
            def consume(batch):
                for row, hist in batch:
                    rows.append(row)
                    if row["status"] == "ok":
                        outcome.ok += 1
                    else:
                        outcome.failed += 1
                        if len(outcome.errors) < 5:
                            outcome.errors.append(f"{row['run_id']}: {row['error']}")
                    if hist is not None:
                        hists.append(hist)
                write_pending()
                bar.update(len(batch))

            for batch in results:
                # every finished batch goes to disk whole, signals held: an interrupt or a kill
                # loses only the runs in flight
                signals.write(lambda: consume(batch))
    except KeyboardInterrupt:
        outcome.interrupted = True
    finally:
        signals.__exit__(None, None, None)
        bar.close()
        write_pending()
        if client is not None:
            client.close()
        outcome.wall_s = time.perf_counter() - t_start
        manifest.update(status="interrupted" if outcome.interrupted else "complete",
                        ok=outcome.ok, failed=outcome.failed, skipped=outcome.skipped,
                        wall_s=round(outcome.wall_s, 3), finished=time.strftime("%Y-%m-%dT%H:%M:%S%z"))
        store.write_manifest(manifest)
    if study.refine and cases is None and not outcome.interrupted:
        from .sweeps import refinement_cases

        extra = refinement_cases(study, store.read_summary())
        if extra:
            more = run_study(study, out=out, jobs=jobs, backend=backend, scheduler=scheduler,
                             progress=progress, batch_size=batch_size, cases=lambda: iter(extra))
            outcome.ok += more.ok
            outcome.failed += more.failed
            outcome.total += more.total
            outcome.errors += more.errors
            outcome.interrupted = more.interrupted
            outcome.wall_s = time.perf_counter() - t_start
    return outcome
