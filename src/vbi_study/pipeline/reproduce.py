"""Run the declared steps of a pipeline file (``pipeline/paper.yaml``): studies -> tables ->
figures -> comparison report.  Every output is derived from stored results only."""

from __future__ import annotations

import math
from pathlib import Path

import yaml

from ..response import METRICS
from .runner import run_study
from .store import atomic_write_bytes
from .study import load_study
from .tables import build_table, load_summary, read_reference, render


def _steps(pipeline_file):
    p = Path(pipeline_file)
    if not p.exists():
        raise ValueError(f"{p}: no such pipeline file")
    spec = yaml.safe_load(p.read_text()) or {}
    steps = spec.get("steps")
    if not isinstance(steps, list) or not steps:
        raise ValueError(f"{p}: steps: expected a non-empty list")
    return p, steps


def under_out(out: Path, rel, field="output") -> Path:
    """``out / rel`` when it stays inside ``out`` (after resolving ``..`` and symbolic links) and
    is not itself a symbolic link; otherwise a ValueError naming the step's field."""
    out = Path(out)
    p = out / str(rel)
    root = out.resolve()
    if Path(str(rel)).is_absolute() or ".." in Path(str(rel)).parts:
        raise ValueError(f"{field}: {rel!r} is outside --out {out}")
    q = p
    while q != out and q != q.parent:
        if q.is_symlink():
            raise ValueError(f"{field}: {q} is a symbolic link; outputs are written only as real files")
        q = q.parent
    target = p.resolve()
    if target != root and root not in target.parents:
        raise ValueError(f"{field}: {rel!r} is outside --out {out}")
    return p


def reproduce(pipeline_file="pipeline/paper.yaml", out="results", jobs=-1):
    """Yield a log line per step."""
    p, steps = _steps(pipeline_file)
    base = p.resolve().parent.parent
    out = Path(out)
    tables = {}
    checks = {}
    for i, step in enumerate(steps):
        if not isinstance(step, dict) or len(step) != 1:
            raise ValueError(f"{p}: steps[{i}]: expected one of run, table, figure, comparison")
        (kind, arg), = step.items()
        if kind == "run":
            study = load_study(base / arg)
            res = run_study(study, out=out, jobs=jobs, progress=False)
            yield f"run {arg}: {res.ok} ok, {res.failed} failed, {res.skipped} stored"
        elif kind == "table":
            df = load_summary(under_out(out, arg["result"], "result"))
            ref = read_reference(arg["reference"]) if arg.get("reference") else None
            t = build_table(df, arg["by"], reference=ref)
            tables[arg["result"]] = t
            stem = under_out(out, arg["output"])
            atomic_write_bytes(stem.with_suffix(".md"), render(t, "markdown", arg["by"]).encode())
            atomic_write_bytes(stem.with_suffix(".csv"), render(t, "csv", arg["by"]).encode())
            yield f"table {arg['result']} -> {stem}.md/.csv"
        elif kind == "figure":
            from .plots import histories

            path = histories(under_out(out, arg["result"], "result"), arg.get("run"), arg["channels"], under_out(out, arg["output"]),
                             title=arg.get("title"))
            yield f"figure -> {path}"
        elif kind == "check":
            from .store import Store
            from .sweeps import design_check, render_check

            df = load_summary(under_out(out, arg["result"], "result"))
            manifest = Store(under_out(out, arg["result"], "result")).read_manifest()
            t = design_check(df, manifest, manifest.get("base_case", {}))
            checks[arg["result"]] = t
            stem = under_out(out, arg["output"])
            atomic_write_bytes(stem.with_suffix(".md"), render_check(t, "markdown").encode())
            atomic_write_bytes(stem.with_suffix(".csv"), render_check(t, "csv").encode())
            yield f"check {arg['result']} -> {stem}.md/.csv"
        elif kind == "stats-table":
            df = load_summary(under_out(out, arg["result"], "result"), arg.get("where"))
            metrics = tuple(arg.get("metrics", METRICS))
            t = build_table(df, arg["by"], metrics)
            stem = under_out(out, arg["output"])
            atomic_write_bytes(stem.with_suffix(".md"), render(t, "markdown", arg["by"]).encode())
            atomic_write_bytes(stem.with_suffix(".csv"), render(t, "csv", arg["by"]).encode())
            yield f"stats table {arg['result']} -> {stem}.md/.csv"
        elif kind == "envelope":
            from .plots import ENVELOPE_METRICS_TEXT, envelopes

            path = envelopes(under_out(out, arg["result"], "result"), arg.get("metrics", ENVELOPE_METRICS_TEXT.split(",")),
                             under_out(out, arg["output"]), title=arg.get("title"))
            yield f"envelope -> {path}"
        elif kind == "critical":
            path = critical_histories(base / arg["study"], out, arg, jobs)
            yield f"critical-speed histories -> {path}"
        elif kind == "design-report":
            text = design_report(checks, arg)
            atomic_write_bytes(under_out(out, arg["output"]), text.encode())
            yield f"design report -> {out / arg['output']}"
        elif kind == "comparison":
            text = comparison_report(tables)
            atomic_write_bytes(under_out(out, arg["output"]), text.encode())
            yield f"comparison -> {out / arg['output']}"
        else:
            raise ValueError(f"{p}: steps[{i}]: unknown step {kind!r}")


def _dev(table, metric):
    """Deviation % row of a metric (dict label -> value), NaN dropped."""
    try:
        row = table.loc[(metric, "deviation %")]
    except KeyError:
        return {}
    return {k: float(v) for k, v in row.items() if not math.isnan(v)}


def _ours(table, metric):
    return {k: float(v) for k, v in table.loc[(metric, "vbi-study")].items()}


def _worst(table, metric):
    d = _dev(table, metric)
    if not d:
        return math.nan, "—"
    k = max(d, key=lambda c: abs(d[c]))
    return d[k], k


def comparison_report(tables: dict) -> str:
    t1, t1c = tables.get("paper-table1"), tables.get("paper-table1-converged")
    t2, t2c = tables.get("paper-table2"), tables.get("paper-table2-converged")
    L = ["# Comparison with Lou & Zeng (2007)", "",
         "Generated by `vbi-study reproduce` from the stored results of `studies/paper-*.yaml`.",
         "Nothing in the model is tuned towards the printed values; deviations are reported as found.",
         "Deviation = 100 (vbi-study / paper − 1). Sign conventions: downward positive, sagging moment positive.", ""]
    L += ["## What was checked before comparing", "",
          "The solver is verified independently of the paper (tests in `tests/`, run by CI):", "",
          "| check | source | tolerance |", "|---|---|---|",
          "| beam frequencies; Section 4 ω1 = 20.847 rad/s | closed form (jπ/L)²√(EI/m) | 1e-13; 0.0015 rad/s |",
          "| moving constant force, undamped and Rayleigh-damped, 1 and 3 modes | Frýba closed-form modal solution | 1e-4 on the peak midspan deflection (dt = 1e-4 s) |",
          "| Section 4 sprung mass: peak beam deflection, sprung-mass displacement and acceleration | separately written sprung mass + modal beam, `scipy.integrate.solve_ivp` (DOP853, rtol 1e-12) | 0.1 % (dt = 5e-4 s) |",
          "| full freight car, n = 1 and 3: all seven Table 1 metrics and the contact-force history | separately written Newton–Euler formulation with contact and bogie forces as multipliers (`tests/newton_euler.py`) | 0.1 % |",
          "| compiled kernel vs full-matrix reference (`vbi_study.reference`) | same equations, assembled densely each step | 1e-9 relative |",
          "| observed order of Wilson-θ and Newmark (max error over 0-0.5 s, Section 4) | slope of log error vs log dt | 2 ± 0.1 |",
          "| halving dt at dt = 3.125e-4 s (Table 1) and 6.25e-5 s (Table 2) | convergence | < 0.1 % on every peak |", ""]
    if t1 is not None:
        L += ["## Table 1 (effect of the number of modes)", ""]
        L += ["| metric | largest deviation at paper dt = 0.005 s | at converged dt = 3.125e-4 s |", "|---|---:|---:|"]
        for m in METRICS:
            a, ka = _worst(t1, m)
            b, kb = _worst(t1c, m) if t1c is not None else (math.nan, "—")
            L.append(f"| {m} | {a:+.2f} % (n = {ka}) | {b:+.2f} % (n = {kb}) |")
        acc = max(abs(v) for v in _dev(t1, "bridge_mid_acc_max").values())
        rest = max(abs(v) for m in METRICS if m != "bridge_mid_acc_max" for v in _dev(t1, m).values())
        mom = list(_ours(t1, "bridge_mid_moment_max").values())
        L += ["", f"With the paper's settings every Table 1 value is reproduced within {rest:.2f} % except the "
              f"midspan acceleration, within {acc:.2f} %. The paper's trend (deflection converged with one "
              f"mode, bending moment needing five) is reproduced: the moment falls {100 * (1 - mom[-1] / mom[0]):.1f} % "
              "from n = 1 to n = 15 (printed: 2.686 to 2.467 MN m, 8.2 %; the paper's text quotes 8.9 %, "
              "i.e. relative to the n = 15 value).", ""]
        L += ["Full table: `results/tables/table1.md`; converged: `results/tables/table1-converged.md`.", ""]
    if t2 is not None:
        L += ["## Table 2 (isolated cosine dip, one mode)", ""]
        L += ["At 27.78 m/s the paper's dt = 0.005 s advances 0.139 m per step: a 0.5 m dip is crossed in "
              "3.6 steps and a 1.0 m dip in 7.2, so the short-dip columns at the paper's dt are under-resolved. "
              "The converged column uses dt = 6.25e-5 s (halving it changes every peak by < 0.1 %).", ""]
        L += ["| metric | deviation range at paper dt | deviation range converged | agrees within 5 % (converged) for la = |",
              "|---|---:|---:|---|"]
        for m in METRICS:
            d = {k: v for k, v in _dev(t2, m).items() if k != "smooth"}
            dc = {k: v for k, v in _dev(t2c, m).items() if k != "smooth"} if t2c is not None else {}
            within = ", ".join(k for k, v in dc.items() if abs(v) <= 5.0) or "none"
            rng = lambda x: f"{min(x.values()):+.1f} … {max(x.values()):+.1f} %" if x else "—"  # noqa: E731
            L.append(f"| {m} | {rng(d)} | {rng(dc)} | {within} |")
        L += ["", "The smooth column equals Table 1, n = 1 (reproduced as above). For the dips the beam "
              "deflection and moment stay within a few per cent of the paper, as the paper's own conclusion "
              "(the dip barely changes them) predicts. The car-body columns (all lengths) and the contact-force and "
              "midspan-acceleration columns of the short dips are **not** reproduced: the printed car-body displacement grows to 1.6e-3 m for 10 m dips and the printed "
              "minimum contact force for the 0.5 m dip is 0.30e5 N, while the printed equations (Eq. 50, 52) "
              "solved to convergence give the values in `results/tables/table2-converged.md`. The deviation "
              "does not shrink with dt, so it is not a time-step effect of this solver; the paper does not "
              "state how its dip enters the approach or which time level its loads use, and we have not "
              "guessed. These are reported as deviations, not fitted.", ""]
        L += ["Full tables: `results/tables/table2.md` (paper dt) and `results/tables/table2-converged.md`.", ""]
    L += ["## Figures 3–6", "",
          "`results/figures/fig3-sprung-mass-displacement.png` … `fig6-midspan-acceleration.png` redraw the "
          "Section 4 time histories (degenerate limit L1 = L2 = Lt = 0, dt = 0.005 s); the same case agrees "
          "with the independent sprung-mass solution to 0.1 % (tests).", ""]
    return "\n".join(L) + "\n"


def critical_histories(study_path, out, arg, jobs):
    """Rerun the stored run with the largest ``metric`` (optionally filtered by ``where``) with
    histories into ``<name>-critical`` and draw them."""
    import copy

    from .plots import histories
    from .study import run_id

    study = load_study(study_path)
    df = load_summary(out / study.name, arg.get("where"))
    ok = df[df["status"] == "ok"]
    row = ok.loc[ok[arg["metric"]].idxmax()]
    chosen = None
    for rid, gv, case in study.cases():
        if rid == row["run_id"]:
            chosen = (rid, gv, case)
            break
        if all(str(row.get(k.replace(".", "_"))) == str(v) for k, v in gv.items() if k != "speed"):
            c = dict(case, speed=float(row["speed"]))
            if run_id(c, study.histories) == row["run_id"]:
                chosen = (row["run_id"], dict(gv, speed=float(row["speed"])), c)
                break
    if chosen is None:
        raise ValueError(f"{study_path}: cannot rebuild the critical run {row['run_id']}")
    crit = copy.copy(study)
    crit.name = f"{study.name}-critical"
    crit.histories = True
    crit.refine = None
    run_study(crit, out=out, jobs=1, progress=False, cases=lambda: iter([chosen]))
    title = arg.get("title") or (f"{study.name}: histories at the critical speed "
                                 f"{float(row['speed']):.2f} m/s (max {arg['metric']})")
    return histories(out / crit.name, chosen[0], arg.get("channels", ["bridge_mid_disp", "bridge_mid_acc"]),
                     under_out(out, arg["output"]), title=title)


def design_report(checks: dict, arg: dict) -> str:
    from .sweeps import render_check

    L = ["# Design checks of the worked studies", "",
         "Generated by `vbi-study reproduce --pipeline pipeline/beyond.yaml` from stored results.",
         "", "**The limits and rules below are EN 1991-2 / EN 1990 Annex A2 figures as quoted in public "
         "notes (see `docs/design-checks.md`). Check them against the standards before any design use.**", "",
         "- Deck acceleration: 3.5 m/s² (ballasted track) or 5.0 m/s² (direct fastened); margin = limit − peak.",
         "- Car-body acceleration b_v: 1.0 (very good), 1.3 (good), 2.0 (acceptable) m/s².",
         "- Damping from EN 1991-2 Table 6.6 where the study says `damping: en1991-table-6.6`.",
         "- Resonance speeds v = n0 d / i (d: regular load spacing; the coach length D for HSLM-A).", "",
         "The example HSLM decks (15 m, 15 t/m, n0 = 6 Hz; 20 m, 18 t/m, n0 = 5 Hz; Table 6.6 damping) are "
         "deliberately light and slender, so the HSLM resonances fall inside the speed range: they show "
         "the checks at work, they are not a design.", ""]
    for name, t in checks.items():
        L += [f"## {name}", "", render_check(t, "markdown")]
        if "deck_acc_pass" in t:
            fails = t[t["deck_acc_pass"] == "FAIL"]
            worst = t.loc[t["deck_acc_max"].idxmax()]
            L += [f"{len(fails)} of {len(t)} cases exceed the deck-acceleration limit; the worst is "
                  f"{worst['deck_acc_max']:.3g} m/s² at {worst['at_speed']:.1f} m/s "
                  f"(limit {worst['deck_acc_limit']} m/s², margin {worst['deck_acc_margin']:+.3g} m/s²).", ""]
    return "\n".join(L) + "\n"
