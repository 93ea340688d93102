"""Pipeline features beyond the paper: trains in studies, refinement, checks, Monte Carlo."""

import textwrap

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from vbi_study import Bridge, SolverSettings, Train, LOU_ZENG_2007_BRIDGE, LOU_ZENG_2007_CAR, simulate
from vbi_study.pipeline.cli import main
from vbi_study.pipeline.study import StudyError, load_study
from vbi_study.trains import hslm_a


def write(tmp_path, text, fname="s.yaml"):
    p = tmp_path / fname
    p.write_text(textwrap.dedent(text))
    return p


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


HSLM = """
name: h
vehicle: {kind: hslm-a, train: A1}
bridge: {span: 15.0, E: 3.5e10, I: 0.31656, mass: 15000.0, damping: en1991-table-6.6, type: prestressed}
speed: 50.0
solver: {dt: 0.002, modes: 1}
grid:
  vehicle.train: [A1, A3]
  speed: {start: 50.0, stop: 58.0, step: 1.0}
refine: {metric: bridge_mid_acc_max, peaks: 1, width: 0.4, step: 0.2}
"""


def test_hslm_study_with_table_6_6_damping_refinement_and_check(tmp_path):
    s = load_study(write(tmp_path, HSLM))
    assert s.base["bridge"]["E"] == 3.5e10  # written without an exponent sign
    assert s.base["bridge"]["damping_ratio"] == pytest.approx(0.0135)
    r = invoke("run", write(tmp_path, HSLM), "--out", tmp_path / "out", "-q")
    assert r.exit_code == 0, r.output
    df = pd.read_parquet(tmp_path / "out" / "h" / "summary.parquet")
    assert df["run_id"].is_unique and set(df["status"]) == {"ok"}
    # 2 trains x 9 speeds, plus 4 refined speeds around each train's peak (inside the range)
    assert len(df) == 18 + 8
    for train, g in df.groupby("vehicle_train"):
        fine = sorted(set(g["speed"]) - set(np.arange(50.0, 58.1, 1.0)))
        assert len(fine) == 4 and all(50.0 <= v <= 58.0 for v in fine)
        peak = g.loc[g["bridge_mid_acc_max"].idxmax(), "speed"]
        # the stored value equals a direct run of the same train and speed
        bridge = Bridge(span=15.0, E=3.5e10, I=0.31656, mass=15000.0, damping_ratio=0.0135)
        direct = simulate(hslm_a(train), bridge, float(peak), solver=SolverSettings(dt=0.002, modes=1),
                          check_resolution=False).peaks()
        row = g.loc[g["speed"] == peak].iloc[0]
        assert row["bridge_mid_acc_max"] == pytest.approx(direct["bridge_mid_acc_max"], rel=1e-9)
        assert row["daf_disp"] == pytest.approx(direct["daf_disp"], rel=1e-9)
    chk = invoke("check", tmp_path / "out" / "h")
    a1 = df[df["vehicle_train"] == "A1"]
    worst = a1["deck_acc_max"].max()  # every section, passage and free-vibration tail
    assert worst >= a1["bridge_mid_acc_max"].max()
    failing = (df.groupby("vehicle_train")["deck_acc_max"].max() > 3.5).any()
    assert chk.exit_code == (1 if failing else 0)
    lines = [line for line in chk.output.splitlines() if line.startswith("| A")]
    assert len(lines) == 2
    assert f"{worst:.4g}" in lines[0] and ("FAIL" if worst > 3.5 else "pass") in lines[0]
    assert "54.0" in lines[0]  # predicted resonance n0 D / 2 for A1 (n0 = 6 Hz, D = 18 m)


def test_freight_train_monte_carlo_table(tmp_path):
    text = """
    name: mc
    vehicle: {kind: train, cars: [{preset: lou-zeng-2007, count: 2}], spacing: 3.0}
    bridge: {preset: lou-zeng-2007}
    speed: 25.0
    irregularity: {kind: random, spectrum: fra, class: 5, band: [2.0, 30.0], components: 100, seed: 4}
    solver: {dt: 0.004, modes: 2}
    seeds: 4
    grid:
      speed: [20.0, 25.0]
    """
    p = write(tmp_path, text)
    assert load_study(p).n_runs == 8
    assert invoke("run", p, "--out", tmp_path / "out", "-q").exit_code == 0
    df = pd.read_parquet(tmp_path / "out" / "mc" / "summary.parquet")
    assert sorted(df["irregularity_seed"].unique()) == [4, 5, 6, 7] and len(df) == 8
    r = invoke("table", tmp_path / "out" / "mc", "--by", "speed", "--format", "csv",
               "--metrics", "bridge_mid_acc_max,car_acc_max_all", "--percentiles", "50")
    assert r.exit_code == 0, r.output
    rows = {(x[0], x[2]): [float(v) for v in x[3:]] for x in (line.split(",") for line in r.output.splitlines()[1:])}
    g = df[df["speed"] == 20.0]["bridge_mid_acc_max"]
    assert rows[("bridge_mid_acc_max", "mean")][0] == pytest.approx(g.mean(), rel=1e-12)
    assert rows[("bridge_mid_acc_max", "std")][0] == pytest.approx(g.std(ddof=1), rel=1e-12)
    assert rows[("bridge_mid_acc_max", "p50")][0] == pytest.approx(g.median(), rel=1e-12)
    # the seed is stored with each run and reproduces it
    one = df.iloc[0]
    again = invoke("run", p, "--out", tmp_path / "out2", "-q")
    df2 = pd.read_parquet(tmp_path / "out2" / "mc" / "summary.parquet").set_index("run_id")
    assert df2.loc[one["run_id"], "bridge_mid_acc_max"] == one["bridge_mid_acc_max"]


def test_train_study_matches_library(tmp_path):
    text = """
    name: tr
    vehicle: {kind: train, cars: [{preset: lou-zeng-2007}, {kind: moving-force, axles: [{offset: 0.0, load: 1.0e5}, {offset: 2.5, load: 1.0e5}]}], spacing: [4.0]}
    bridge: {preset: lou-zeng-2007}
    speed: 27.78
    solver: {dt: 0.004, modes: 3}
    """
    assert invoke("run", write(tmp_path, text), "--out", tmp_path / "o", "-q").exit_code == 0
    row = pd.read_parquet(tmp_path / "o" / "tr" / "summary.parquet").iloc[0]
    from vbi_study import MovingForces
    direct = simulate(Train((LOU_ZENG_2007_CAR, MovingForces((0.0, 2.5), (1e5, 1e5))), gaps=4.0),
                      LOU_ZENG_2007_BRIDGE, 27.78, solver=SolverSettings(dt=0.004, modes=3),
                      check_resolution=False).peaks()
    for k in ("bridge_mid_disp_max", "contact_force_min", "car_acc_max_all", "daf_moment"):
        assert row[k] == pytest.approx(direct[k], rel=1e-9)


def test_train_from_csv(tmp_path):
    (tmp_path / "axles.csv").write_text("offset,load\n0,1.5e5\n2.5,1.5e5\n12,1.2e5\n")
    text = f"""
    name: c
    vehicle: {{kind: csv, path: {tmp_path / 'axles.csv'}}}
    bridge: {{preset: lou-zeng-2007}}
    speed: 30.0
    solver: {{dt: 0.004, modes: 2}}
    """
    assert invoke("run", write(tmp_path, text), "--out", tmp_path / "o", "-q").exit_code == 0
    row = pd.read_parquet(tmp_path / "o" / "c" / "summary.parquet").iloc[0]
    from vbi_study import MovingForces
    direct = simulate(MovingForces((0.0, 2.5, 12.0), (1.5e5, 1.5e5, 1.2e5)), LOU_ZENG_2007_BRIDGE, 30.0,
                      solver=SolverSettings(dt=0.004, modes=2), check_resolution=False).peaks()
    assert row["bridge_mid_moment_max"] == pytest.approx(direct["bridge_mid_moment_max"], rel=1e-12)


BAD = [
    (HSLM.replace("train: A1}", "train: A11}"), "vehicle.train", "unknown HSLM-A train 'A11'"),
    (HSLM.replace("start: 50.0, stop: 58.0", "start: 58.0, stop: 50.0"), "grid.speed", "empty range"),
    (HSLM.replace("[A1, A3]", "[A1, A12]"), "grid.vehicle.train", "unknown HSLM-A train 'A12'"),
    (HSLM.replace("type: prestressed", "type: timber"), "bridge.type", "expected one of"),
    ("""
name: r
vehicle: {preset: lou-zeng-2007}
bridge: {preset: lou-zeng-2007}
speed: 20.0
irregularity: {kind: random, spectrum: fra, class: 4, band: [0.5, 100.0]}
""", "irregularity.band", "outside the fra spectrum's range"),
    ("""
name: r
vehicle: {preset: lou-zeng-2007}
bridge: {preset: lou-zeng-2007}
speed: 20.0
irregularity: {kind: random, spectrum: fra, class: 9}
""", "irregularity.class", "FRA track classes are 1..6"),
]


@pytest.mark.parametrize("text,field,needle", BAD)
def test_bad_beyond_input_fails_before_any_run(tmp_path, text, field, needle):
    p = write(tmp_path, text, "bad.yaml")
    with pytest.raises(StudyError) as e:
        load_study(p)
    msg = str(e.value)
    assert field in msg and needle in msg and "\n" not in msg
    r = CliRunner().invoke(main, ["run", str(p), "--out", str(tmp_path / "out")])
    assert r.exit_code == 2 and not (tmp_path / "out").exists()


def test_train_of_k_paper_cars_by_default(tmp_path):
    p = write(tmp_path, """
    name: k
    vehicle: {kind: train, count: 3, spacing: 3.0}
    bridge: {preset: lou-zeng-2007}
    speed: 20.0
    """)
    s = load_study(p)
    cars = s.base["vehicle"]["cars"]
    assert len(cars) == 3 and cars[0]["mc"] == LOU_ZENG_2007_CAR.mc and cars[2]["Lt"] == LOU_ZENG_2007_CAR.Lt
