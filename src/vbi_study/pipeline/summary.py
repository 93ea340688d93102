"""Stage "store", the table side: a worker's results -> one summary table per batch.

Every part of a store gets the same columns and types: integers in :data:`INT_COLUMNS`, every
other number float64, and a value Parquet cannot hold makes its run failed, not the batch.
"""

from __future__ import annotations

import math

import numpy as np

from ..response import ALL_METRICS
from .worker import Part, Repeated, as_rows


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


def rows_table(rows, columns):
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
    if isinstance(values, Repeated):  # typed as a list of that value would be
        if not values.n:
            return _column(name, [])
        one = _column(name, [values.value])
        return None if one is None else pa.repeat(one[0], values.n)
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
    order :func:`rows_table` gives), or None where some column needs the row-wise typing."""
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
        tables.append(rows_table([row for row, _ in result.rows], columns))
    table = tables[0] if len(tables) == 1 else pa.concat_tables(tables, promote_options="default")
    if hists:
        import pyarrow.compute as pc

        ok = table.filter(pc.equal(table.column("status"), "ok")).column("run_id").to_pylist()
        ok = set(ok)
        hists = [h for h in hists if h.column("run_id")[0].as_py() in ok]
    return table, histories_table(hists)


def histories_table(hists):
    import pyarrow as pa

    return pa.concat_tables(hists, promote_options="default") if hists else None
