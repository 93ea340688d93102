"""No input can break the study loader (issue 11).

Every hostile or absurd study below fails through the real CLI (``python -m vbi_study``) with
exit code 2, exactly one line on stderr of the form ``<file>:<line>: <field>: <problem>``, in
well under a second of loading, and nothing written under ``--out``.  The limits can be raised
with ``--limit`` / ``Limits``, and the defaults admit every committed study.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vbi_study.pipeline.limits import DEFAULT, Limits
from vbi_study.pipeline.study import StudyError, load_study

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", ""))

BASE = """name: x
vehicle: {preset: lou-zeng-2007}
bridge: {preset: lou-zeng-2007}
speed: 27.78
solver: {method: wilson-theta, dt: 0.005, modes: 1}
"""
RANDOM = "irregularity: {kind: random, spectrum: fra, class: 4, components: 100, seed: 1}\n"


def laughs(indent=""):
    rows = [f'{indent}l0: &l0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    rows += [f"{indent}l{i}: &l{i} [" + ", ".join([f"*l{i - 1}"] * 10) + "]" for i in range(1, 10)]
    return "\n".join(rows) + "\n"


def _csv(rows):
    return "offset,load\n" + "".join(f"{r}\n" for r in rows)


def fifo(tmp):
    os.mkfifo(tmp / "axles.csv")
    return BASE.replace("vehicle: {preset: lou-zeng-2007}", "vehicle: {kind: csv, path: axles.csv}")


def csv_study(rows):
    def make(tmp):
        (tmp / "axles.csv").write_text(_csv(rows))
        return BASE.replace("vehicle: {preset: lou-zeng-2007}", "vehicle: {kind: csv, path: axles.csv}")
    return make


G = BASE + "grid:\n"
# (id, study text (str, bytes or a function of tmp_path), field, line)
CASES = [
    ("range-nan", G + "  speed: {start: .nan, stop: 30.0, step: 1.0}\n", "grid.speed.start", 7),
    ("range-inf", G + "  speed: {start: 10.0, stop: .inf, step: 1.0}\n", "grid.speed.stop", 7),
    ("range-1e8", G + "  speed: {start: 1.0, stop: 100000001.0, step: 1.0}\n", "grid.speed", 7),
    ("step-1e-9", G + "  speed: {start: 10.0, stop: 20.0, step: 1.0e-9}\n", "grid.speed", 7),
    ("grid-1e8", G + "  speed: {linspace: [10.0, 20.0, 10000]}\n  bridge.span: {linspace: [10.0, 20.0, 10000]}\n",
     "grid.speed", 7),
    ("linspace-1e9", G + "  speed: {linspace: [10.0, 20.0, 1.0e+9]}\n", "grid.speed", 7),
    ("seeds-1e9", BASE + RANDOM + "seeds: 1000000000\n", "seeds", 7),
    ("modes-1e6", BASE.replace("modes: 1", "modes: 1000000"), "solver.modes", 5),
    ("modes-1e30", BASE.replace("modes: 1", "modes: 1.0e+30"), "solver.modes", 5),
    ("dt-1e-9", BASE.replace("dt: 0.005", "dt: 1.0e-9"), "solver.dt", 5),
    ("speed-1e-6", BASE.replace("speed: 27.78", "speed: 1.0e-6"), "speed", 4),
    ("span-1e9", BASE.replace("{preset: lou-zeng-2007}\nspeed", "{preset: lou-zeng-2007, span: 1.0e+9}\nspeed"),
     "bridge.span", 3),
    ("tail-1e9", BASE.replace("modes: 1}", "modes: 1, tail: 1.0e+9}"), "solver.tail", 5),
    ("grid-speed-1e-6", G + "  speed: [20.0, 1.0e-6]\n", "grid.speed", 7),
    ("dt-1e-9-under-a-grid", BASE.replace("dt: 0.005", "dt: 1.0e-9") + "grid:\n  solver.modes: [1, 3]\n",
     "solver.dt", 5),
    ("grid-dt-1e-9", G + "  solver.dt: [0.005, 1.0e-9]\n", "grid.solver.dt", 7),
    ("train-10000-cars", BASE.replace("vehicle: {preset: lou-zeng-2007}",
                                      "vehicle: {kind: train, cars: [{preset: lou-zeng-2007, count: 10000}], spacing: 3.0}"),
     "vehicle.cars[0].count", 2),
    ("train-list-10000", BASE.replace("vehicle: {preset: lou-zeng-2007}",
                                      "vehicle:\n  kind: train\n  spacing: 3.0\n  cars: ["
                                      + ", ".join(["{preset: lou-zeng-2007}"] * 10000) + "]"),
     "vehicle.cars[3330]", 5),  # the YAML node limit fires first
    ("train-list-1000", BASE.replace("vehicle: {preset: lou-zeng-2007}",
                                     "vehicle:\n  kind: train\n  spacing: 3.0\n  cars: ["
                                     + ", ".join(["{preset: lou-zeng-2007}"] * 1000) + "]"),
     "vehicle.cars", 5),
    ("train-count-1e9", BASE.replace("vehicle: {preset: lou-zeng-2007}",
                                     "vehicle: {kind: train, count: 1.0e+9, spacing: 3.0}"), "vehicle.count", 2),
    ("csv-200000-axles", csv_study([f"{i * 2.5},1.0e5" for i in range(200_000)]), "vehicle.path", 2),
    ("csv-short-row", csv_study(["0.0,1.0e5", "2.5"]), "vehicle.path", 2),
    ("csv-fifo", fifo, "vehicle.path", 2),
    ("components-1e9", BASE + RANDOM.replace("components: 100", "components: 1000000000"),
     "irregularity.components", 6),
    ("seed-beyond-int64", BASE + RANDOM.replace("seed: 1", "seed: 100000000000000000000000"),
     "irregularity.seed", 6),
    ("laughs-top", BASE + laughs(), "l3[7]", 9),
    ("laughs-section", BASE.replace("solver: {method: wilson-theta, dt: 0.005, modes: 1}",
                                    "solver:\n" + laughs("  ")), "solver.l3[7]", 9),
    ("nesting-1e4", BASE + "description: " + "[" * 10_000 + "]" * 10_000 + "\n", "description[0]", 6),
    ("nesting-1e5", BASE + "grid:\n  speed: " + "[" * 100_000 + "]" * 100_000 + "\n", "grid.speed[0]", 7),
    ("nesting-1e4-mappings", BASE + "grid:\n  speed: " + "{a: " * 10_000 + "1" + "}" * 10_000 + "\n",
     "grid.speed.a.a.a.a.a.a...", 7),
    ("nesting-40", BASE + "grid:\n  speed: " + "[" * 40 + "]" * 40 + "\n", "grid.speed[0][0][0][0][0][0]...", 7),
    ("latin-1", (BASE + "description: caf\xe9 cr\xe8me\n").encode("latin-1"), "encoding", 6),
    ("utf-16", BASE.encode("utf-16"), "encoding", 1),
    ("utf-16-no-bom", BASE.encode("utf-16-le"), "encoding", 1),
    ("huge-file", BASE + ("# padding\n" * 200_000), "file", 1),
    ("many-nodes", G + "  speed: [" + ", ".join(["1"] * 60_000) + "]\n", "grid.speed[9978]", 7),
    ("invalid-last-of-9000", G + "  speed: [" + ", ".join(["20.0"] * 9_000) + ", -1.0]\n", "grid.speed", 7),
    ("name-300", BASE.replace("name: x", "name: " + "a" * 300), "name", 1),
    ("name-newline", BASE.replace("name: x", 'name: "abc\\n"'), "name", 1),
    ("reference-table-nope", BASE + "reference: {table: nope}\n", "reference.table", 6),
    ("theta-1e10", BASE.replace("modes: 1}", "modes: 1, theta: 1.0e+10}"), "solver.theta", 5),
    ("theta-1.2", BASE.replace("modes: 1}", "modes: 1, theta: 1.2}"), "solver.theta", 5),
    ("newmark-beta", BASE.replace("method: wilson-theta", "method: newmark, beta: 0.1"), "solver.beta", 5),
    ("newmark-gamma", BASE.replace("method: wilson-theta", "method: newmark, gamma: 0.4"), "solver.gamma", 5),
    ("mass-1e-300", BASE.replace("vehicle: {preset: lou-zeng-2007}", "vehicle: {preset: lou-zeng-2007, mc: 1.0e-300}"),
     "vehicle.mc", 2),
    ("bridge-mass-1e-300", BASE.replace("{preset: lou-zeng-2007}\nspeed", "{preset: lou-zeng-2007, mass: 1.0e-300}\nspeed"),
     "bridge.mass", 3),
    ("dip-beyond-span", BASE + "irregularity: {kind: cosine-dip, depth: 1.0e-3, length: 1.0, position: 25.0}\n",
     "irregularity.position", 6),
    ("dip-before-span", BASE + "irregularity: {kind: cosine-dip, depth: 1.0e-3, length: 1.0, position: -3.0}\n",
     "irregularity.position", 6),
    ("dip-longer-than-span", BASE + "irregularity: {kind: cosine-dip, depth: 1.0e-3, length: 30.0, position: 10.0}\n",
     "irregularity.length", 6),
    ("grid-dip-beyond-span", BASE + "irregularity: {kind: cosine-dip, depth: 1.0e-3, length: 1.0, position: 10.0}\n"
     "grid:\n  irregularity.position: [10.0, 40.0]\n", "grid.irregularity.position", 8),
    ("axis-and-zip", G + "  speed: [10.0, 20.0]\n  zip:\n    - {speed: [30.0, 40.0], solver.modes: [1, 3]}\n",
     "grid.zip[0].speed", 9),
    ("two-zips", G + "  zip:\n    - {speed: [30.0, 40.0], solver.modes: [1, 3]}\n"
     "    - {speed: [10.0, 20.0], solver.dt: [0.005, 0.002]}\n", "grid.zip[1].speed", 9),
    ("overlapping-keys", G + "  irregularity: [{kind: smooth}]\n  irregularity.length: [1.0, 2.0]\n",
     "grid.irregularity.length", 8),
    ("grid-seeds", BASE + RANDOM + "grid:\n  seeds: [1, 2]\n", "grid.seeds", 8),
    ("grid-seed-smooth", G + "  irregularity.seed: [1, 2]\n", "grid.irregularity.seed", 7),
    ("null-speed", BASE.replace("speed: 27.78", "speed: null"), "speed", 4),
    ("null-axis", G + "  speed: null\n", "grid.speed", 7),
    ("null-zip-value", G + "  zip:\n    - {speed: [30.0, null], solver.modes: [1, 3]}\n", "grid.zip[0].speed", 8),
    ("spacing-negative", BASE.replace("vehicle: {preset: lou-zeng-2007}",
                                      "vehicle:\n  kind: train\n  count: 2\n  spacing: -1.0"), "vehicle.spacing", 5),
    ("huge-integer", BASE.replace("speed: 27.78", "speed: 1" + "0" * 400), "speed", 4),
    ("huge-integer-seed", BASE + RANDOM.replace("seed: 1", "seed: 1" + "0" * 400), "irregularity.seed", 6),
    ("zip-speed-negative", G + "  zip:\n    - {speed: [30.0, -4.0], solver.modes: [1, 3]}\n", "grid.zip[0].speed", 8),
]


def _write(tmp_path, text) -> Path:
    p = tmp_path / "study.yaml"
    if callable(text):
        text = text(tmp_path)
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text)
    return p


def _cli(*args, timeout=60):
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "vbi_study", *map(str, args)], capture_output=True, text=True,
                       env=ENV, timeout=timeout, cwd=ROOT)
    return r, time.perf_counter() - t0


@pytest.fixture(scope="module")
def startup(tmp_path_factory):
    """Wall time of the CLI failing on a trivially invalid study (interpreter and imports)."""
    tmp = tmp_path_factory.mktemp("startup")
    p = tmp / "s.yaml"
    p.write_text(BASE.replace("speed: 27.78", "speed: fast"))
    best = min(_cli("expand", p)[1] for _ in range(2))
    return best


@pytest.mark.parametrize("text,field,line", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
@pytest.mark.parametrize("command", ["run", "expand"])
def test_hostile_study_fails_in_one_line(tmp_path, startup, command, text, field, line):
    p = _write(tmp_path, text)
    out = tmp_path / "out"
    args = [command, p] + (["--out", out] if command == "run" else [])
    r, wall = _cli(*args)
    lines = r.stderr.splitlines()
    assert r.returncode == 2, r.stderr[-2000:]
    assert len(lines) == 1, r.stderr[-2000:]
    m = re.match(rf"^{re.escape(str(p))}:(\d+): (\S+): \S", lines[0])
    assert m, lines[0]
    assert (m.group(2), int(m.group(1))) == (field, line), lines[0]
    for _ in range(2):  # the machine may be shared: a slow start-up is retried, a slow load is not
        if wall - startup < 1.0:
            break
        wall = min(wall, _cli(*args)[1])
    assert wall - startup < 1.0, (wall, startup)
    assert not out.exists()
    assert r.stdout == ""


@pytest.mark.parametrize("text,field,line", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_hostile_study_loads_in_under_a_second(tmp_path, text, field, line):
    p = _write(tmp_path, text)
    t0 = time.perf_counter()
    with pytest.raises(StudyError) as e:
        load_study(p)
    assert time.perf_counter() - t0 < 1.0
    assert e.value.field == field and e.value.line == line and "\n" not in str(e.value)


@pytest.mark.parametrize("args,needle", [
    (["--batch-size", "0"], "--batch-size: must be >= 1, got 0"),
    (["--batch-size", "many"], "--batch-size: expected an integer, got 'many'"),
    (["--jobs", "nonsense"], "--jobs: expected an integer, got 'nonsense'"),
    (["--jobs", "0"], "--jobs: must be >= 1 (or -1), got 0"),
    (["--limit", "steps"], "--limit expects NAME=VALUE"),
    (["--limit", "nope=3"], "unknown limit 'nope'"),
    (["--limit", "runs=0"], "--limit runs: must be a positive integer"),
])
def test_bad_options_fail_in_one_line(tmp_path, args, needle):
    p = _write(tmp_path, BASE)
    r, _ = _cli("run", p, "--out", tmp_path / "out", *args)
    lines = r.stderr.splitlines()
    assert r.returncode == 2 and len(lines) == 1 and needle in lines[0], r.stderr
    assert not (tmp_path / "out").exists()


def test_limits_can_be_raised(tmp_path):
    p = _write(tmp_path, BASE.replace("modes: 1", "modes: 600"))
    r, _ = _cli("expand", p)
    assert r.returncode == 2 and "--limit modes=600" in r.stderr
    r, _ = _cli("expand", p, "--limit", "modes=600", "--limit", "runs=10")
    assert r.returncode == 0, r.stderr
    assert load_study(p, limits=Limits(modes=600)).base["solver"]["modes"] == 600
    q = _write(tmp_path, G + "  speed: {start: 10.0, stop: 20.0, step: 1.0}\n")
    r, _ = _cli("expand", q, "--limit", "runs=5")
    assert r.returncode == 2 and "11 runs" in r.stderr and "--limit runs=11" in r.stderr
    with pytest.raises(StudyError, match="limit runs = 5"):
        load_study(q, limits=Limits(runs=5))
    assert load_study(q, limits=Limits(runs=11)).n_runs == 11
    # the rows option of expand keeps its older spelling
    r, _ = _cli("expand", q, "--limit", "2")
    assert r.returncode == 0 and r.stdout.splitlines()[-1] == "... 9 more"


@pytest.mark.parametrize("study", sorted((ROOT / "studies").glob("*.yaml")), ids=lambda p: p.stem)
def test_default_limits_admit_every_committed_study(study):
    t0 = time.perf_counter()
    s = load_study(study)
    assert s.n_runs <= DEFAULT.runs and time.perf_counter() - t0 < 2.0


def test_default_limits_admit_the_benchmark_and_a_long_train(tmp_path):
    bench = _write(tmp_path, BASE.replace("modes: 1", "modes: 5") + "grid:\n"
                   "  speed: {linspace: [10.0, 60.0, 1000]}\n  bridge.damping_ratio: {linspace: [0.0, 0.05, 1000]}\n")
    t0 = time.perf_counter()
    assert load_study(bench).n_runs == 1_000_000
    assert time.perf_counter() - t0 < 2.0
    one = _write(tmp_path, G + "  speed: {linspace: [10.0, 60.0, 1000000]}\n")
    t0 = time.perf_counter()
    assert load_study(one).n_runs == 1_000_000
    assert time.perf_counter() - t0 < 2.0
    train = _write(tmp_path, BASE.replace("vehicle: {preset: lou-zeng-2007}",
                                          "vehicle: {kind: train, cars: [{preset: lou-zeng-2007, count: 20}], spacing: 3.0}")
                   .replace("dt: 0.005, modes: 1", "dt: 0.001, modes: 30").replace("27.78", "10.0"))
    assert load_study(train).base["solver"]["modes"] == 30


def test_generated_axes_keep_the_historical_values():
    """The vectorised expansion gives the values (so the run ids) of the historical one:
    ``round(x, 12)`` of numpy floats for linspace, of Python floats for ranges."""
    import math

    import numpy as np

    from vbi_study.pipeline.validate import axis_values

    rng = np.random.default_rng(7)
    for _ in range(200):
        a, b = sorted(float(x) for x in rng.uniform(-50.0, 100.0, 2))
        n = int(rng.integers(2, 3000))
        old = [float(round(x, 12)) for x in np.linspace(a, b, n)]
        assert [x.hex() for x in axis_values({"linspace": [a, b, n]})] == [x.hex() for x in old]
        h = float(rng.choice([0.1, 0.25, 0.01, 1e-3, 0.5, 2.5, 1 / 3]))
        count = int(math.floor((b - a) / h + 1e-9)) + 1
        old = [float(round(a + i * h, 12)) for i in range(count)]
        assert [x.hex() for x in axis_values({"start": a, "stop": b, "step": h})] == [x.hex() for x in old]
