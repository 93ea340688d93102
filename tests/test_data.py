"""The tables vendored in the package (src/vbi_study/data/) are the shared reference files."""

from conftest import PACKAGE_DATA, REPO, SHARED


def test_vendored_tables_equal_shared_reference():
    # shared/ lies beside the checkout (REPO.parent / "shared"), in CI as here
    assert SHARED == REPO.parent / "shared" / "reference"
    assert SHARED.is_dir(), f"{SHARED} missing: the reference data must sit beside the checkout"
    vendored = sorted(PACKAGE_DATA.glob("*.csv"))
    both = [p for p in vendored if (SHARED / p.name).exists()]
    assert {p.name for p in both} >= {"paper-table1.csv", "paper-table2.csv", "hslm-a.csv",
                                      "ttb2d-paper-car.csv"}
    for p in both:
        assert p.read_bytes() == (SHARED / p.name).read_bytes(), p.name
