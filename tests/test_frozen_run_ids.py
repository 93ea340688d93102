"""Run identity is frozen: the ids the committed studies expand to do not change by accident.

A run id decides whether a stored run is reused, so a refactor of loading, resolution or
expansion that changes one silently recomputes (or, worse, mixes) results.  The frozen values in
``tests/data/frozen-run-ids.json`` were written from the code of 2026-12-14 (after the
store-integrity change, which changed identity on purpose); a change that means to change
identity (a new model version, a new resolved key) regenerates that file and says so.  The
committed HTML reports are a second, independent witness: every expanded id is in their run
tables.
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


#: the committed HTML reports list every run of their study (the run stores are not committed)
REPORTED = ("paper-table1", "paper-table2", "hslm-a-15m", "hslm-a-20m", "freight-train-fra")


@pytest.mark.parametrize("name", REPORTED)
def test_committed_reports_hold_every_expanded_run(name):
    html = (ROOT / "results" / "reports" / f"{name}.html").read_text()
    ids = expanded_ids(f"studies/{name}.yaml")
    missing = [i for i in ids if i not in html]
    assert not missing, f"{len(missing)} run ids of studies/{name}.yaml are not in results/reports/{name}.html"


def test_every_committed_study_is_frozen():
    assert sorted(FROZEN) == sorted(str(p.relative_to(ROOT)) for p in (ROOT / "studies").glob("*.yaml"))
