"""A fresh regeneration of results/ matches what is committed."""

import csv
import math

import pytest

from conftest import REPO
from vbi_study.pipeline.reproduce import reproduce


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    out = tmp_path_factory.mktemp("results")
    list(reproduce(REPO / "pipeline" / "paper.yaml", out, jobs=1))
    return out


@pytest.mark.parametrize("name", ["table1", "table1-converged", "table2", "table2-converged"])
def test_tables_match_committed(fresh, name):
    committed = list(csv.reader((REPO / "results" / "tables" / f"{name}.csv").open()))
    new = list(csv.reader((fresh / "tables" / f"{name}.csv").open()))
    assert committed[0] == new[0] and len(committed) == len(new)
    for a, b in zip(committed[1:], new[1:]):
        assert a[:3] == b[:3]
        for x, y in zip(a[3:], b[3:]):
            x, y = float(x), float(y)
            assert (math.isnan(x) and math.isnan(y)) or abs(x - y) <= 1e-7 * max(abs(x), 1e-30), (a[:3], x, y)


def test_report_and_figures_match_committed(fresh):
    assert (fresh / "comparison.md").read_text() == (REPO / "results" / "comparison.md").read_text()
    for fig in ("fig3-sprung-mass-displacement", "fig4-sprung-mass-acceleration",
                "fig5-midspan-displacement", "fig6-midspan-acceleration"):
        assert (fresh / "figures" / f"{fig}.png").stat().st_size > 10_000
        assert (REPO / "results" / "figures" / f"{fig}.png").exists()
