import csv
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
REPO = HERE.parent
SHARED = REPO.parent / "shared" / "reference"
# the reference tables are also vendored in the package (identical copies: tests/test_data.py)
PACKAGE_DATA = REPO / "src" / "vbi_study" / "data"


def read_paper_table(name):
    """{metric: {column: value}} from a transcribed paper table."""
    path = SHARED / name if (SHARED / name).exists() else PACKAGE_DATA / name
    rows = [r for r in csv.reader(path.open()) if r and not r[0].startswith("#")]
    header = rows[0]
    return {r[0]: {h: float(x) for h, x in zip(header[2:], r[2:])} for r in rows[1:]}


@pytest.fixture(scope="session")
def table1():
    return read_paper_table("paper-table1.csv")


@pytest.fixture(scope="session")
def table2():
    return read_paper_table("paper-table2.csv")
