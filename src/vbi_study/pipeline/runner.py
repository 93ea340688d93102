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

from ..response import ALL_METRICS, run_flags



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


class RunError(Exception):
    """A study that cannot go on (store unwritable, Dask cluster gone): one line, exit 1."""


#: seconds to connect to a Dask scheduler (also the TCP handshake with a wrong-protocol server)
DASK_CONNECT_TIMEOUT_S = 10.0
#: seconds to wait for a first Dask worker, or for any worker after all were lost
DASK_WORKER_TIMEOUT_S = 20.0


def _meta_row(rid, case, gcols):
    return {**flatten(case), **gcols}


def execute_batch(items, histories: bool, input_dir=None):
    """Worker entry point around :func:`run_batch` that never raises: input paths resolve from
    the study's folder; a batch that raises anything (MemoryError included) is split and each
    run retried alone, and a run that still raises is recorded failed with its message."""
    from .build import inputs_from

    with inputs_from(input_dir):
        return _isolated(items, histories)


def _isolated(items, histories):
    try:
        return run_batch(items, histories)
    except Exception as exc:
        if len(items) > 1:
            return [r for item in items for r in _isolated([item], histories)]
        rid, case, gcols = items[0]
        row, _ = _failed(rid, exc)
        row.update(_meta_row(rid, case, gcols))
        return [(row, None)]


def _table(rows, columns):
    """A summary table of ``rows``; a row holding a value Parquet cannot store (an integer past
    64 bits, say) is stored failed with the reason and that value left empty."""
    import pyarrow as pa

    rows = [_typed({c: r.get(c) for c in columns} | r) for r in rows]
    try:
        return pa.Table.from_pylist(rows)
    except (pa.ArrowException, OverflowError, TypeError, ValueError):
        pass
    good = []
    for r in rows:
        try:
            pa.Table.from_pylist([r])
            good.append(r)
            continue
        except (pa.ArrowException, OverflowError, TypeError, ValueError):
            pass
        bad = []
        for k, v in list(r.items()):
            try:
                pa.array([v])
                if k in INT_COLUMNS and isinstance(v, int) and not -2**63 <= v < 2**63:
                    raise OverflowError
            except (pa.ArrowException, OverflowError, TypeError, ValueError):
                bad.append(f"{k} = {v!r}")
                r[k] = None
        r.update({m: math.nan for m in ALL_METRICS}, status="failed",
                 error=f"cannot store the result: {', '.join(bad)} does not fit a Parquet column")
        good.append(r)
    return pa.Table.from_pylist(good)


def _histories_table(hists):
    import pyarrow as pa

    return pa.concat_tables(hists, promote_options="default") if hists else None


def _die_with_parent():
    """Worker initialiser: on Linux the kernel kills this worker when the study process dies,
    even by SIGKILL, so no orphan keeps computing (elsewhere a no-op)."""
    try:
        import ctypes
        import signal as _signal

        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        libc.prctl(PR_SET_PDEATHSIG, _signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):
        pass


def _warm():
    import pyarrow  # noqa: F401
    import vbi_study.batch  # noqa: F401  (the compiled kernels load from numba's cache)
    import vbi_study.simulation  # noqa: F401

    return os.getpid()


def prestart():
    """Start the worker process (and its imports) while the study is still being read; the
    study then runs on it without waiting (about a second saved on small studies)."""
    from joblib.externals.loky import get_reusable_executor
    from joblib.externals.loky import reusable_executor

    if getattr(reusable_executor, "_executor", None) is not None:
        return  # workers already up (a library caller running several studies)
    get_reusable_executor(max_workers=1, timeout=60, initializer=_die_with_parent).submit(_warm)


class _LokyEngine:
    """Batches in worker processes (one worker for ``jobs = 1`` too), so a signal can stop a
    study whatever the kernel is doing: the workers are killed, not asked."""

    def __init__(self, n_jobs):
        from joblib.externals.loky import get_reusable_executor

        self.n_jobs = n_jobs
        with warnings.catch_warnings():  # resizing the pre-started worker waits for its imports
            warnings.simplefilter("ignore", UserWarning)
            self.executor = get_reusable_executor(max_workers=n_jobs, timeout=60,
                                                  initializer=_die_with_parent)

    def submit(self, fn, *args):
        return self.executor.submit(fn, *args)

    def wait(self, futures):
        from concurrent.futures import FIRST_COMPLETED, wait

        done, _ = wait(futures, timeout=0.5, return_when=FIRST_COMPLETED)
        return done

    def result(self, fut, batch, histories, input_dir):
        try:
            return fut.result()
        except Exception as exc:  # the worker died (killed, out of memory): retry each run alone
            from concurrent.futures.process import BrokenProcessPool

            if not isinstance(exc, BrokenProcessPool) and "Terminated" not in type(exc).__name__:
                raise
            self.__init__(self.n_jobs)
            if len(batch) > 1:
                out = []
                for item in batch:
                    out.extend(self.result(self.submit(execute_batch, [item], histories, input_dir),
                                           [item], histories, input_dir))
                return out
            rid, case, gcols = batch[0]
            row, _ = _failed(rid, RuntimeError(f"the worker process died running it ({type(exc).__name__})"))
            row.update(_meta_row(rid, case, gcols))
            return [(row, None)]

    def abort(self):
        self.executor.shutdown(wait=False, kill_workers=True)

    def close(self):
        pass


def _probe_dask(address: str, timeout: float):
    """A Dask scheduler greets every TCP connection at once with its handshake (a msgpack map
    holding ``compression`` and ``python``).  Check that greeting with a plain socket before the
    client connects, so an address where something else listens (an HTTP server, say) is one
    line after ``timeout`` s instead of a client that waits forever."""
    import socket

    if not (address.startswith("tcp://") or "://" not in address):
        return
    hostport = address.split("://", 1)[-1].rstrip("/")
    host, _, port = hostport.rpartition(":")
    try:
        port = int(port)
    except ValueError:
        raise RunError(f"--scheduler {address!r}: expected tcp://HOST:PORT") from None
    deadline = time.monotonic() + timeout
    try:
        with socket.create_connection((host.strip("[]"), port), timeout=timeout) as sock:
            data = b""
            while b"compression" not in data and len(data) < 4096:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                sock.settimeout(left)
                chunk = sock.recv(4096)
                if not chunk:
                    break
                data += chunk
    except socket.timeout:
        data = b""
    except OSError as exc:
        raise RunError(f"cannot reach the Dask scheduler {address!r}: {exc.strerror or exc}") from None
    if b"compression" not in data:
        raise RunError(f"{address!r} did not answer as a Dask scheduler within {timeout:g} s "
                       "(wrong address or protocol?)")


class _DaskEngine:
    """Batches on the workers of a Dask cluster (never in the client)."""

    def __init__(self, scheduler, n_jobs, timeout):
        try:
            import distributed
        except ImportError:
            raise RunError("--backend dask needs the optional extra: pip install 'vbi-study[dask]'") from None
        self.timeout = timeout
        self.cluster = None
        try:
            if scheduler:
                self.where = scheduler
                _probe_dask(scheduler, min(DASK_CONNECT_TIMEOUT_S, timeout))
                self.client = distributed.Client(scheduler, timeout=min(DASK_CONNECT_TIMEOUT_S, timeout))
            else:
                self.cluster = distributed.LocalCluster(n_workers=n_jobs, threads_per_worker=1,
                                                        processes=True, dashboard_address=None)
                self.where = self.cluster.scheduler_address
                self.client = distributed.Client(self.cluster)
        except RunError:
            raise
        except Exception as exc:
            raise RunError(f"cannot reach the Dask scheduler {scheduler!r} within "
                           f"{min(DASK_CONNECT_TIMEOUT_S, timeout):g} s ({type(exc).__name__}: "
                           f"{str(exc).splitlines()[0] if str(exc) else ''})") from None
        try:
            self.client.wait_for_workers(1, timeout=timeout)
        except Exception:
            self.close()
            raise RunError(f"no Dask worker joined the scheduler {self.where} within {timeout:g} s") from None
        self.no_workers_since = None

    def submit(self, fn, *args):
        return self.client.submit(fn, *args, pure=False)

    def wait(self, futures):
        import distributed

        try:
            done, _ = distributed.wait(list(futures), timeout=0.5, return_when="FIRST_COMPLETED")
        except TimeoutError:
            done = set()
        if not done:
            self._check_workers()
        return done

    def _check_workers(self):
        n = len(self.client.scheduler_info().get("workers", {}))
        if n:
            self.no_workers_since = None
        elif self.no_workers_since is None:
            self.no_workers_since = time.monotonic()
        elif time.monotonic() - self.no_workers_since > self.timeout:
            raise RunError(f"all Dask workers of {self.where} were lost; none came back within "
                           f"{self.timeout:g} s")

    def result(self, fut, batch, histories, input_dir):
        try:
            while True:  # a finished result held by a worker that is lost is computed again
                try:
                    return fut.result(timeout=0.5)
                except TimeoutError:
                    self._check_workers()
        except RunError:
            raise
        except Exception as exc:  # e.g. KilledWorker: the batch's runs are failed, the rest go on
            out = []
            for rid, case, gcols in batch:
                row, _ = _failed(rid, exc)
                row.update(_meta_row(rid, case, gcols))
                out.append((row, None))
            return out

    def abort(self):
        import logging

        # the study stops here with one line; Dask's own complaints about the abandoned
        # transfers (asyncio "Task exception was never retrieved", gathers rescheduled) are noise
        for name in ("distributed", "asyncio"):
            logging.getLogger(name).setLevel(logging.CRITICAL)
        self.close()

    def close(self):
        for thing in (getattr(self, "client", None), self.cluster):
            if thing is not None:
                try:
                    thing.close()
                except Exception:
                    pass
        self.client = None
        self.cluster = None


def run_study(study, out="results", jobs: int = -1, backend: str = "loky",
              scheduler: str | None = None, force: bool = False, progress: bool = True,
              batch_size: int | None = None, cases=None, wait: bool = False, repair: bool = False,
              dask_timeout: float = DASK_WORKER_TIMEOUT_S) -> Outcome:
    """Run every pending run of ``study`` and store the results in ``out/<name>/``.

    Takes the store's writer lock (``StoreLocked`` when another run holds it, unless ``wait``),
    removes what a crash left (temporary files, unpublished parts), verifies every stored part
    (``StoreError`` naming a damaged one; ``repair`` sets damaged batches aside and reruns their
    runs), then runs what is not stored whole: runs stored ok with everything the study records
    are skipped, unless ``force``.  ``cases`` (a callable returning (run_id, grid values, case)
    tuples) replaces the study's grid; it is how the refinement around resonance peaks adds its
    runs."""
    from .store import Store, StoreError

    if backend not in ("loky", "dask"):
        raise ValueError(f"unknown backend {backend!r} (loky or dask)")
    out = Path(out)
    root = out / study.name
    if out.resolve() not in root.resolve().parents or root.is_symlink():
        raise ValueError(f"study name {study.name!r} would write outside {out}")
    store = Store(root.resolve())
    store.lock(wait=wait)
    try:
        try:
            store.adopt_legacy()
            store.cleanup()
            bad = store.verify()
        except OSError as exc:
            raise StoreError(f"cannot prepare {root}: {exc.strerror or exc}") from None
        if bad:
            if not repair:
                k, rel, problem = bad[0]
                more = f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""
                raise StoreError(f"{root / rel}: damaged part: {problem}{more}; "
                                 "`vbi-study run STUDY --repair` sets its runs aside and computes them again")
            store.set_aside(sorted({k for k, _, _ in bad}))
        return _run_locked(study, store, out, jobs, backend, scheduler, force, progress, batch_size,
                           cases, dask_timeout, repaired=sorted({r for _, r, _ in bad}))
    finally:
        store.unlock()


def _run_locked(study, store, out, jobs, backend, scheduler, force, progress, batch_size, cases,
                dask_timeout, repaired=()):
    from .store import StoreError, provenance

    cases_fn = cases or study.cases
    t_start = time.perf_counter()
    done = set() if force and cases is None else store.finished_ids(need_histories=study.histories)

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
    manifest = dict(meta, status="running", out=str(store.root), grid_columns=grid_cols,
                    metrics=list(ALL_METRICS), run_ids=sorted(current), pid=os.getpid(),
                    backend=backend, repaired=list(repaired))
    try:
        store.write_manifest(manifest)
    except OSError as exc:
        raise StoreError(f"cannot write {store.manifest_path}: {exc.strerror or exc}") from None

    ncpu = os.cpu_count() or 1
    n_jobs = ncpu if jobs in (None, -1, 0) else max(1, int(jobs))
    if batch_size is None:
        batch_size = max(1, min(2000, math.ceil(n_pending / (4 * n_jobs)))) if n_pending else 1
    n_jobs = max(1, min(n_jobs, math.ceil(n_pending / batch_size) if n_pending else 1))
    if backend == "loky" and n_pending <= 16:
        n_jobs = 1  # one worker starts faster than a pool, and stores a small study in grid order
    input_dir = str(study.base_dir)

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

    signals = _Interrupts()
    bar = _progress(n_pending, progress)
    engine = None
    error = None

    def store_batch(result):
        rows, hists = [], []
        for row, hist in result:
            rows.append(row)
            if hist is not None and row["status"] == "ok":
                hists.append(hist)
        table = _table(rows, columns)
        ok_ids = {r for r, st in zip(table.column("run_id").to_pylist(), table.column("status").to_pylist())
                  if st == "ok"}
        hist = _histories_table([h for h in hists if h.column("run_id")[0].as_py() in ok_ids])
        try:
            store.commit(table, hist, meta)
        except OSError as exc:
            raise StoreError(f"cannot write results to {store.root}: {exc.strerror or exc}; "
                             "nothing of the batch was stored, run again to resume") from None
        for row in table.to_pylist():
            if row["status"] == "ok":
                outcome.ok += 1
            else:
                outcome.failed += 1
                if len(outcome.errors) < 5:
                    outcome.errors.append(f"{row['run_id']}: {row['error']}")
        bar.update(len(rows))

    signals.__enter__()
    try:
        if n_pending:
            engine = (_DaskEngine(scheduler, n_jobs, dask_timeout) if backend == "dask"
                      else _LokyEngine(n_jobs))
            pending = {}
            source = batches()
            exhausted = False
            while True:
                while not exhausted and len(pending) < 2 * n_jobs:
                    b = next(source, None)
                    if b is None:
                        exhausted = True
                        break
                    pending[engine.submit(execute_batch, b, study.histories, input_dir)] = b
                if not pending:
                    break
                for fut in engine.wait(pending):
                    b = pending.pop(fut)
                    result = engine.result(fut, b, study.histories, input_dir)
                    # every finished batch goes to disk whole, signals held: an interrupt or a
                    # kill loses only the runs in flight
                    signals.write(lambda: store_batch(result))
    except KeyboardInterrupt:
        outcome.interrupted = True
    except (RunError, StoreError) as exc:
        error = exc
    finally:
        signals.__exit__(None, None, None)
        if engine is not None:
            (engine.abort if outcome.interrupted or error else engine.close)()
        bar.close()
        if not outcome.interrupted and error is None:
            try:
                store.compact(meta)
            except OSError:
                pass  # superseded rows stay; readers take the latest, the next run compacts
        outcome.wall_s = time.perf_counter() - t_start
        try:
            ok, failed = store.counts(current)
        except Exception:
            ok, failed = outcome.ok, outcome.failed
        status = "interrupted" if outcome.interrupted else ("failed" if error else "complete")
        manifest.update(status=status, ok=ok, failed=failed, missing=len(current) - ok - failed,
                        computed_ok=outcome.ok, computed_failed=outcome.failed, skipped=outcome.skipped,
                        wall_s=round(outcome.wall_s, 3), finished=time.strftime("%Y-%m-%dT%H:%M:%S%z"))
        if error is not None:
            manifest["error"] = str(error)
        try:
            store.write_manifest(manifest)
        except OSError:
            pass  # a full disk: the manifest still says running; readers see no writer -> interrupted
    if error is not None:
        raise error
    if study.refine and cases is None and not outcome.interrupted:
        from .sweeps import refinement_cases

        extra = refinement_cases(study, store.read_summary())
        if extra:
            more = _run_locked(study, store, out, jobs, backend, scheduler, False, progress, batch_size,
                               lambda: iter(extra), dask_timeout)
            outcome.ok += more.ok
            outcome.failed += more.failed
            outcome.total += more.total
            outcome.errors += more.errors
            outcome.interrupted = more.interrupted
            outcome.wall_s = time.perf_counter() - t_start
    return outcome
