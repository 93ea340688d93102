"""The Parquet store of a study: ``<out>/<name>/summary.parquet/``, ``histories.parquet/``,
``manifest.json``.

Both datasets are directories of part files that pandas reads whole
(``pd.read_parquet(dir)``).  Every part and the manifest are written atomically (temporary
file, then ``os.replace``), so an interrupted study leaves only complete files; a resumed
study appends new parts.  Provenance (study text, resolved base case, package version, git
commit, timestamp) is in the manifest and in every part's key-value metadata.
"""

from __future__ import annotations

import json
import os
import subprocess
import tempfile
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from .. import __version__


def atomic_write_bytes(path: Path, data: bytes):
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_table(path: Path, table: pa.Table):
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        pq.write_table(table, tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def git_commit(where) -> str | None:
    """HEAD of the git checkout holding ``where`` (the study file), with ``+dirty`` when that
    checkout has uncommitted changes; None outside git."""
    try:
        def git(*args):
            return subprocess.run(["git", *args], cwd=where, capture_output=True, text=True, timeout=5)

        head = git("rev-parse", "HEAD")
        if head.returncode != 0:
            return None
        dirty = git("status", "--porcelain", "--untracked-files=no").stdout.strip()
        return head.stdout.strip() + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return None


def provenance(study) -> dict:
    return {"study": study.name, "study_file": str(study.path), "study_yaml": study.text,
            "base_case": study.base, "package": "vbi-study", "version": __version__,
            "git_commit": git_commit(Path(study.path).resolve().parent), "timestamp": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "n_runs": study.n_runs, "grid_keys": study.grid_keys(), "reference": study.reference}


class Store:
    """The on-disk results of one study."""

    def __init__(self, root: Path):
        self.root = Path(root)
        self.summary_dir = self.root / "summary.parquet"
        self.histories_dir = self.root / "histories.parquet"
        self.manifest_path = self.root / "manifest.json"

    def _parts(self, d: Path):
        return sorted(d.glob("part-*.parquet")) if d.exists() else []

    def _next_index(self, d: Path) -> int:
        parts = self._parts(d)
        return int(parts[-1].stem.split("-")[1]) + 1 if parts else 0

    def read_summary(self, columns=None, current_only: bool = True):
        """All stored rows; with ``current_only`` just the runs of the study as last run (rows of
        runs the study no longer contains, e.g. after its grid or the model's inputs changed, stay
        on disk but are left out)."""
        import pandas as pd

        parts = self._parts(self.summary_dir)
        if not parts:
            return pd.DataFrame()
        df = pd.concat([pq.read_table(p, columns=columns).to_pandas() for p in parts], ignore_index=True)
        ids = self.read_manifest().get("run_ids") if current_only else None
        if ids is not None and "run_id" in df:
            df = df[df["run_id"].isin(set(ids))].reset_index(drop=True)
        return df

    def finished_ids(self) -> set:
        parts = self._parts(self.summary_dir)
        done = set()
        for p in parts:
            t = pq.read_table(p, columns=["run_id", "status"])
            for rid, st in zip(t.column("run_id").to_pylist(), t.column("status").to_pylist()):
                if st == "ok":
                    done.add(rid)
        return done

    def drop_not_ok(self):
        """Rewrite parts holding failed rows without them (so a rerun adds no duplicates)."""
        for p in self._parts(self.summary_dir):
            t = pq.read_table(p)
            if "status" not in t.column_names:
                continue
            keep = [s == "ok" for s in t.column("status").to_pylist()]
            if all(keep):
                continue
            t2 = t.filter(pa.array(keep))
            if t2.num_rows:
                atomic_write_table(p, t2.replace_schema_metadata(t.schema.metadata))
            else:
                p.unlink()

    def clear(self):
        for d in (self.summary_dir, self.histories_dir):
            for p in self._parts(d):
                p.unlink()

    def write_summary(self, rows: list[dict], meta: dict):
        if not rows:
            return
        table = pa.Table.from_pylist(rows)
        from .columns import with_units; table = with_units(table)  # noqa: E702  units + descriptions per field
        table = table.replace_schema_metadata({b"vbi_study": json.dumps(meta, default=str).encode()})
        i = self._next_index(self.summary_dir)
        atomic_write_table(self.summary_dir / f"part-{i:06d}.parquet", table)

    def write_histories(self, tables: list[pa.Table], meta: dict):
        if not tables:
            return
        table = pa.concat_tables(tables, promote_options="default")
        table = table.replace_schema_metadata({b"vbi_study": json.dumps(meta, default=str).encode()})
        i = self._next_index(self.histories_dir)
        atomic_write_table(self.histories_dir / f"part-{i:06d}.parquet", table)

    def write_manifest(self, manifest: dict):
        atomic_write_bytes(self.manifest_path, json.dumps(manifest, indent=2, default=str).encode())

    def read_manifest(self) -> dict:
        if not self.manifest_path.exists():
            return {}
        return json.loads(self.manifest_path.read_text())
