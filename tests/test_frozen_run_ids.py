"""Run identity is frozen: the ids the committed studies expand to do not change by accident.

A run id decides whether a stored run is reused, so a refactor of loading, resolution or
expansion that changes one silently recomputes (or, worse, mixes) results.  The frozen values in
``tests/data/frozen-run-ids.json`` were written from the code of 2026-12-14 (after the
store-integrity change, which changed identity on purpose); a change that means to change
identity (a new model version, a new resolved key) regenerates that file and says so.  The
committed result stores are a second, independent witness: every expanded id is in their
manifests.
"""

import hashlib
import json
from pathlib import Path

import pytest

from vbi_study.pipeline.study import load_study

ROOT = Path(__file__).resolve().parents[1]
FROZEN = json.loads((ROOT / "tests" / "data" / "frozen-run-ids.json").read_text())


def expanded_ids(path):
    from vbi_study.pipeline.expand import expand

    return list(expand(load_study(ROOT / path)).run_ids)


@pytest.mark.parametrize("path", sorted(FROZEN))
def test_committed_study_run_ids_are_frozen(path):
    ids = expanded_ids(path)
    want = FROZEN[path]
    assert len(ids) == want["runs"]
    assert ids[:3] == want["first"]
    assert hashlib.sha256("\n".join(ids).encode()).hexdigest() == want["sha256_of_ids"]


@pytest.mark.parametrize("path", sorted(FROZEN))
def test_committed_results_hold_every_expanded_run(path):
    name = load_study(ROOT / path).name
    manifest = json.loads((ROOT / "results" / name / "manifest.json").read_text())
    missing = set(expanded_ids(path)) - set(manifest["run_ids"])
    assert not missing, f"{len(missing)} run ids of {path} are not in results/{name}"


def test_every_committed_study_is_frozen():
    assert sorted(FROZEN) == sorted(str(p.relative_to(ROOT)) for p in (ROOT / "studies").glob("*.yaml"))
