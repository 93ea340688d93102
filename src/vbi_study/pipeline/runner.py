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
from .columns import column_name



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
        if non_finite([peaks[m] for m in ALL_METRICS])[0]:
            row.update({m: math.nan for m in ALL_METRICS}, status="failed", error=NON_FINITE)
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


class _Memo:
    """Per-batch caches keyed by the identity of the case sections.  The expansion shares one
    dict per distinct section value between runs, and a pickled batch keeps that sharing, so
    each distinct section is flattened, hashed or built once per batch, not once per run."""

    def __init__(self):
        self.store = {}

    def get(self, what, obj, make):
        key = (what, id(obj))
        hit = self.store.get(key)
        if hit is None:
            hit = self.store[key] = (obj, make(obj))  # keeps obj alive: ids stay unique
        return hit[1]


def _batch_key(case, memo):
    """Runs that share vehicle, gravity and integrator (all but dt) go through one kernel call."""
    def solver_key(s):
        s = dict(s)
        s.pop("dt")
        return json.dumps(s, sort_keys=True)

    return (memo.get("vehicle-key", case["vehicle"], lambda v: json.dumps(v, sort_keys=True)),
            float(case["gravity"]), memo.get("solver-key", case["solver"], solver_key))


class Part:
    """What a worker sends back for one batch: the runs of the batch kernel as columns (one
    list per summary column), the others as ``(row, histories)`` pairs."""

    def __init__(self, columns=None, rows=None):
        self.columns = columns or {}
        self.rows = rows or []

    def __len__(self):
        return len(self.columns.get("run_id", ())) + len(self.rows)


def _failed_group(out, members, exc):
    out.extend(_failed(rid, exc) for rid, _ in members)


def run_peaks_batch(items, memo=None):
    """Peaks of many smooth, cosine-dip or random-track runs through
    :func:`vbi_study.batch.crossing_peaks`: a :class:`Part` whose columns hold the metrics,
    flags, status and step count of every run that ran, and whose rows hold the failures."""
    from ..batch import crossing_peaks
    from .build import build_bridge, build_irregularity, build_models

    memo = memo or _Memo()
    failed: list = []
    groups: dict = {}
    for rid, case in items:
        groups.setdefault(_batch_key(case, memo), []).append((rid, case))
    cols: dict[str, list] = {"run_id": [], "warnings": [], "n_steps": [], "elapsed_s": []}
    metrics = []

    def built(what, spec, make):
        try:
            return memo.get(what, spec, make), None
        except Exception as exc:  # every run sharing the section fails the same way
            return None, exc

    for members in groups.values():
        t0 = time.perf_counter()
        try:
            first = build_models(members[0][1])
        except Exception as exc:  # the whole group shares the failing vehicle or solver
            _failed_group(failed, members, exc)
            continue
        vehicle, solver, gravity = first["vehicle"], first["solver"], first["gravity"]
        runs, ok = [], []
        for rid, case in members:
            bridge, exc = built("bridge", case["bridge"], build_bridge)
            irr, exc2 = built("irregularity", case["irregularity"], build_irregularity)
            speed, acc, dt = case["speed"], case["acceleration"], case["solver"]["dt"]
            exc = exc or exc2
            if exc is None and not (speed > 0 and math.isfinite(speed)):
                exc = ValueError(f"speed must be positive, got {speed!r}")
            if exc is None and not (dt > 0 and math.isfinite(dt)):
                exc = ValueError(f"solver.dt must be positive, got {dt!r}")
            if exc is not None:
                failed.append(_failed(rid, exc))
                continue
            runs.append((bridge, float(speed), float(acc), irr, float(dt), case.get("approach")))
            ok.append(rid)
        if not runs:
            continue
        steps: list = []
        try:
            peaks = crossing_peaks(vehicle, runs, solver, gravity, extended=True, steps=steps)
        except Exception as exc:  # e.g. one run that cannot be planned: each run alone
            if len(runs) == 1:
                failed.append(_failed(ok[0], exc))
                continue
            peaks, steps = [], []
            for rid, run in zip(ok, runs):
                try:
                    st: list = []
                    peaks.append(crossing_peaks(vehicle, [run], solver, gravity, extended=True, steps=st)[0])
                    steps.append(st[0])
                except Exception as exc1:
                    failed.append(_failed(rid, exc1))
                    peaks.append(None)
                    steps.append(None)
            keep = [i for i, p in enumerate(peaks) if p is not None]
            ok, runs, steps = [ok[i] for i in keep], [runs[i] for i in keep], [steps[i] for i in keep]
            peaks = np.array([peaks[i] for i in keep]).reshape(len(keep), len(ALL_METRICS))
        warn = _run_warnings(runs, solver, peaks, memo)
        each = (time.perf_counter() - t0) / max(len(runs), 1)
        cols["run_id"] += ok
        cols["warnings"] += warn
        cols["n_steps"] += steps
        cols["elapsed_s"] += [each] * len(ok)
        metrics.append(peaks)
    if cols["run_id"]:
        values = np.concatenate(metrics)
        bad = non_finite(values)
        for i, m in enumerate(ALL_METRICS):
            cols[m] = values[:, i]
        cmin = cols["contact_force_min"]
        cols["contact_loss"] = np.isfinite(cmin) & (cmin < 0.0)
        status = np.where(bad, "failed", "ok").tolist()
        cols["status"] = status
        cols["error"] = ["" if not b else NON_FINITE for b in bad]
        if bad.any():
            for i, m in enumerate(ALL_METRICS):
                cols[m] = np.where(bad, np.nan, cols[m])
    return Part(cols if cols["run_id"] else None, failed)


#: metrics every run must produce as finite numbers (the kernel's peaks of the bridge)
_FINITE_REQUIRED = [ALL_METRICS.index(m) for m in ("bridge_mid_disp_max", "bridge_mid_acc_max",
                                                    "bridge_mid_moment_max", "deck_acc_max", "deck_disp_max")]
def non_finite(values) -> np.ndarray:
    """Rows of ``values`` (columns :data:`ALL_METRICS`) that cannot be physics: a bridge peak
    that is not a finite number, or any infinite metric (NaN is "not in its window", e.g. the car
    metrics of moving forces)."""
    values = np.atleast_2d(values)
    return ~np.all(np.isfinite(values[:, _FINITE_REQUIRED]), axis=1) | np.any(np.isinf(values), axis=1)


NON_FINITE = ("non-finite result: the response overflowed or is not a number (the inputs are "
              "outside the range where the model holds)")


def _run_warnings(runs, solver, peaks, memo):
    """The warnings of each run, as the one-by-one path records them: resolution of the highest
    mode (once per bridge and dt) and of the shortest wavelength, and contact loss."""
    from ..simulation import (ModelValidityWarning, ResolutionWarning, mode_resolution,
                              wavelength_resolution, warn_contact_loss)

    res, model = ResolutionWarning.__name__, ModelValidityWarning.__name__
    out = []
    cmin = peaks[:, ALL_METRICS.index("contact_force_min")]
    for (bridge, speed, acc, irr, dt, _), c in zip(runs, cmin):
        key = ("mode-resolution", bridge, solver.modes, dt)
        w = memo.store.get(key)
        if w is None:
            m = mode_resolution(bridge, solver if dt == solver.dt else _with_dt(solver, dt))
            w = memo.store[key] = [f"{res}: {m}"] if m else []
        m = wavelength_resolution(irr, speed, dt)
        if m:
            w = w + [f"{res}: {m}"]
        if c < 0.0:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", ModelValidityWarning)
                warn_contact_loss(float(c))
            w = w + [f"{model}: {x.message}" for x in caught]
        out.append("; ".join(dict.fromkeys(w)) if len(w) > 1 else (w[0] if w else ""))
    return out


def _with_dt(solver, dt):
    return type(solver)(**{**solver.__dict__, "dt": dt})


#: surfaces whose peak-only runs take the batch kernel (:func:`vbi_study.batch.supports`)
FAST_KINDS = ("smooth", "cosine-dip", "random")


def run_batch(items, histories: bool):
    """Worker entry point: a list of (run_id, case, grid columns) -> :class:`Part`.

    Runs without histories on a smooth, cosine-dip or random surface take the batch kernel; the
    rest (histories, sampled profiles) run one by one through ``simulate``.  Each row carries
    the flattened case and the grid columns; each distinct combination of case sections is
    flattened once per batch."""
    memo = _Memo()
    fast, slow = [], []
    where = {}  # run id -> (flattened sections, scalar columns)
    for rid, case, gcols in items:
        where[rid] = _meta_parts(case, gcols, memo)
        kind = case["irregularity"]["kind"]
        (fast if not histories and kind in FAST_KINDS else slow).append((rid, case))
    part = run_peaks_batch(fast, memo) if fast else Part()
    part.rows.extend(run_one(rid, case, histories) for rid, case in slow)
    for row, _ in part.rows:
        flat, scalars = where[row["run_id"]]
        row.update(flat)
        row.update(scalars)
    if part.columns:
        ids = part.columns["run_id"]
        flats = [where[rid][0] for rid in ids]
        scalars = [where[rid][1] for rid in ids]
        names = {}
        for d in {id(f): f for f in flats}.values():
            names.update(dict.fromkeys(d, 0))
        for d in scalars[:1] + [d for d in scalars[1:] if d.keys() != scalars[0].keys()]:
            names.update(dict.fromkeys(d, 1))
        for k, from_scalars in names.items():
            if k not in part.columns:
                part.columns[k] = [d.get(k) for d in (scalars if from_scalars else flats)]
    return part


def _meta_parts(case, gcols, memo):
    """``(flattened sections, other columns)`` of a run: the first shared by every run with
    the same section objects."""
    secs = tuple(v for v in case.values() if isinstance(v, dict))
    key = tuple(map(id, secs))
    flat = memo.store.get(("flat", key))
    if flat is None:
        flat = {}
        for k, v in case.items():
            if isinstance(v, dict):
                flat.update(flatten(v, k))
        memo.store[("flat", key)] = flat
        memo.store[("flat-keep", key)] = secs  # the ids stay unique while the batch runs
    scalars = {k: (json.dumps(v, sort_keys=True) if isinstance(v, list) else v)
               for k, v in case.items() if not isinstance(v, dict)}
    scalars.update(gcols)
    return flat, scalars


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
            return [r for item in items for r in as_rows(_isolated([item], histories))]
        rid, case, gcols = items[0]
        row, _ = _failed(rid, exc)
        row.update(_meta_row(rid, case, gcols))
        return [(row, None)]


def as_rows(result) -> list:
    """A worker's result as ``(row, histories)`` pairs (a :class:`Part`'s columns unrolled)."""
    if isinstance(result, list):
        return result
    rows = list(result.rows)
    cols = result.columns
    if cols:
        names = list(cols)
        values = [cols[k].tolist() if isinstance(cols[k], np.ndarray) else cols[k] for k in names]
        rows += [(dict(zip(names, vals)), None) for vals in zip(*values)]
    return rows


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


#: the result columns of every row, in the order the one-by-one rows hold them
RESULT_COLUMNS = ("run_id", *ALL_METRICS, "contact_loss", "status", "error", "warnings", "n_steps", "elapsed_s")
_NUMBER_TYPES = {int, float}


def _column(name, values):
    """One summary column as Arrow, typed as :func:`_typed` types rows (integers in
    :data:`INT_COLUMNS`, every other number float64); None where a value cannot be typed so."""
    import pyarrow as pa

    if isinstance(values, np.ndarray):
        return pa.array(values)
    types = set(map(type, values))
    types.discard(type(None))
    if not types:
        return pa.nulls(len(values))
    if types <= _NUMBER_TYPES:
        if name in INT_COLUMNS:
            return pa.array([None if v is None else int(v) for v in values], type=pa.int64())
        return pa.array(values, type=pa.float64())
    if types == {bool}:
        return pa.array(values, type=pa.bool_())
    if types == {str}:
        return pa.array(values, type=pa.string())
    return None


def _columns_table(cols: dict, columns):
    """The summary table of a :class:`Part`'s columns (every study column present, in the
    order :func:`_table` gives), or None where some column needs the row-wise typing."""
    import pyarrow as pa

    m = len(cols["run_id"])
    names = list(columns) + [c for c in RESULT_COLUMNS if c not in columns]
    names += [c for c in cols if c not in set(names)]
    arrays = []
    for c in names:
        v = cols.get(c)
        try:
            a = pa.nulls(m) if v is None else _column(c, v)
        except (pa.ArrowException, OverflowError, TypeError, ValueError):
            a = None
        if a is None:
            return None
        arrays.append(a)
    try:
        return pa.Table.from_arrays(arrays, names=names)
    except (pa.ArrowException, OverflowError, TypeError, ValueError):
        return None


def summary_table(result, columns):
    """``(summary table, histories of its ok runs)`` of a worker's result (:class:`Part` or
    ``(row, histories)`` pairs)."""
    import pyarrow as pa

    if isinstance(result, list):
        result = Part(rows=result)
    tables = []
    if result.columns:
        t = _columns_table(result.columns, columns)
        if t is None:  # a value the fast typing does not cover: type it row by row
            result = Part(rows=as_rows(result))
        else:
            tables.append(t)
    hists = [h for row, h in result.rows if h is not None and row["status"] == "ok"]
    if result.rows:
        tables.append(_table([row for row, _ in result.rows], columns))
    table = tables[0] if len(tables) == 1 else pa.concat_tables(tables, promote_options="default")
    if hists:
        import pyarrow.compute as pc

        ok = table.filter(pc.equal(table.column("status"), "ok")).column("run_id").to_pylist()
        ok = set(ok)
        hists = [h for h in hists if h.column("run_id")[0].as_py() in ok]
    return table, _histories_table(hists)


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
                    out.extend(as_rows(self.result(self.submit(execute_batch, [item], histories, input_dir),
                                           [item], histories, input_dir)))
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
        table, hist = summary_table(result, columns)
        try:
            store.commit(table, hist, meta)
        except OSError as exc:
            raise StoreError(f"cannot write results to {store.root}: {exc.strerror or exc}; "
                             "nothing of the batch was stored, run again to resume") from None
        status = table.column("status").to_pylist()
        n_ok = status.count("ok")
        outcome.ok += n_ok
        outcome.failed += len(status) - n_ok
        if n_ok < len(status) and len(outcome.errors) < 5:
            ids, errors = table.column("run_id").to_pylist(), table.column("error").to_pylist()
            outcome.errors += [f"{r}: {e}" for r, st, e in zip(ids, status, errors) if st != "ok"][:5 - len(outcome.errors)]
        bar.update(table.num_rows)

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
