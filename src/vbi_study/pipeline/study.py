"""A study: its runs' identity (:func:`run_id`), the :class:`Study` that validation yields, and
:func:`load_study`, the entry point of the stages load (:mod:`.load`) and validate
(:mod:`.schema`, :mod:`.resolve`, :mod:`.validate`, :mod:`.limits`).

A study is a base case plus an optional ``grid``.  Grid keys are dotted paths into the study
(``solver.modes``, ``speed``, ``bridge.damping_ratio``, ``vehicle.mc``, ``irregularity.length``,
or a whole sub-tree such as ``irregularity``); each value is a list, ``{linspace: [a, b, n]}``
or ``{start: a, stop: b, step: h}`` (stop included when it lies on the step).  The special key
``zip`` holds groups of axes varied together.  The runs are the Cartesian product of all axes.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .resolve import SECTIONS, resolve_case, resolve_section, resolve_solver, set_path
from .schema import SCHEMA, StudyError, is_number

#: what callers import from here (the validate stage's names re-exported for them)
__all__ = ["Study", "StudyError", "load_study", "run_id", "normalise", "identity_fragment", "grid_axes",
           "validate_case", "SCHEMA", "SECTIONS", "resolve_case", "resolve_section", "resolve_solver",
           "set_path", "is_number"]


# --- grid ---------------------------------------------------------------------------------

def _axis_values(spec, err, field):
    """The values of one grid axis (counted before they are built: ``pipeline/validate.py``)."""
    from .validate import axis_count, axis_values

    axis_count(spec, err, field)
    return axis_values(spec)


def grid_axes(grid, err, limits=None):
    """List of axes; each axis is (keys tuple, list of value tuples).  Checked as
    :func:`load_study` checks them (run count, repeated keys) with ``limits``."""
    from .limits import DEFAULT
    from .validate import Axis, grid_plan

    specs, _ = grid_plan(grid, 1, err, limits or DEFAULT)
    return [(ax.keys, ax.values) for ax in (Axis(f, k, g) for f, k, g in specs)]


# --- normalisation and hashing ------------------------------------------------------------

def normalise(x):
    """Canonical form for hashing: numbers as floats (1 == 1.0, 1e-3 == 0.001), sorted keys."""
    if isinstance(x, bool) or x is None or isinstance(x, str):
        return x
    if is_number(x) or isinstance(x, np.number):
        return float(x)
    if isinstance(x, dict):
        return {k: normalise(x[k]) for k in sorted(x)}
    if isinstance(x, (list, tuple)):
        return [normalise(v) for v in x]
    raise TypeError(f"cannot normalise {x!r}")


def identity_fragment(histories: bool) -> str:
    """What the run id holds besides the resolved case: what is recorded and the model version
    (:data:`vbi_study.model_version.MODEL_VERSION`).  Input files enter the case itself as their
    content hash (``vehicle.sha256``, ``irregularity.sha256``)."""
    from ..model_version import MODEL_VERSION

    return _canonical({"histories": bool(histories), "model_version": MODEL_VERSION})


def _hash_fragments(frag: dict, ident: str) -> str:
    text = "{" + ",".join(f'"{k}":{frag[k]}' for k in sorted(frag)) + f',"~identity":{ident}' + "}"
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def run_id(case: dict, histories: bool = False) -> str:
    """Run identity (16 hex digits): hash of the resolved case (input files by content), whether
    histories are recorded, and the model version.  Equal to the ids :meth:`Study.cases` yields."""
    return _hash_fragments({k: _canonical(v) for k, v in case.items()}, identity_fragment(histories))


def _canonical(x) -> str:
    """The canonical text of a value in the run id: compact JSON of :func:`normalise` (a finite
    number is written by ``float.__repr__`` directly, as the JSON encoder writes it)."""
    if type(x) is float or (type(x) is int and abs(x) < 2**53):
        f = float(x)
        if math.isfinite(f):
            return repr(f)
    return json.dumps(normalise(x), sort_keys=True, separators=(",", ":"))


# --- the study ----------------------------------------------------------------------------

@dataclass
class Study:
    path: Path
    text: str
    name: str
    raw: dict
    base: dict
    axes: list
    histories: bool
    seeds: int
    reference: dict | None
    refine: dict | None = None

    @property
    def base_dir(self) -> Path:
        """The study file's folder: relative input paths resolve from here."""
        return Path(self.path).resolve().parent

    @property
    def n_runs(self) -> int:
        n = self.seeds
        for _, values in self.axes:
            n *= len(values)
        return n

    def grid_keys(self) -> list[str]:
        keys = [k for ks, _ in self.axes for k in ks]
        return keys + (["irregularity.seed"] if self.seeds > 1 else [])

    def cases(self):
        """Yield ``(run_id, grid_values, case)`` for every run, in grid order.

        Sections the grid does not touch are resolved once and shared; touched sections are
        resolved once per distinct value (memoised), and the run id is hashed from cached
        canonical fragments, so expanding 10^5 runs takes about a second.  Treat the yielded
        cases as read-only."""
        value_lists = [values for _, values in self.axes]
        keys = [ks for ks, _ in self.axes]
        raw_irr = self.raw.get("irregularity")
        seed0 = raw_irr.get("seed", 0) if isinstance(raw_irr, dict) else 0
        memo: dict = {}
        base_frag = {k: _canonical(v) for k, v in self.base.items()}
        ident = identity_fragment(self.histories)

        def section(name, patch, span):
            key = (name, json.dumps(patch, sort_keys=True, default=str), span)
            hit = memo.get(key)
            if hit is None:
                raw = {name: copy.deepcopy(self.raw.get(name))} if name in self.raw else {}
                for k, v in patch:
                    set_path(raw, k, v)
                value = resolve_section(name, raw, _raise_plain, span, self.base_dir)
                hit = memo[key] = (value, _canonical(value))
            return hit

        for combo in itertools.product(*value_lists):
            gv = {}
            patches: dict[str, list] = {}
            top = {}
            for ks, vals in zip(keys, combo):
                for k, v in zip(ks, vals):
                    gv[k] = v
                    head = k.split(".", 1)[0]
                    if head in SECTIONS:
                        patches.setdefault(head, []).append((k, v))
                    else:
                        top[head] = v
            case = dict(self.base)
            frag = dict(base_frag)
            for k, v in top.items():
                case[k] = v
                frag[k] = _canonical(v)
            if "bridge" in patches:
                case["bridge"], frag["bridge"] = section("bridge", patches["bridge"], None)
            span = case["bridge"]["span"]
            for name in ("vehicle", "solver"):
                if name in patches:
                    case[name], frag[name] = section(name, patches[name], None)
            if "irregularity" in patches or ("bridge" in patches and case["irregularity"].get("kind") == "cosine-dip"
                                             and "position" not in (raw_irr or {})):
                case["irregularity"], frag["irregularity"] = section("irregularity", patches.get("irregularity", []), span)
            for s in range(self.seeds):
                c, f = case, frag
                if self.seeds > 1:
                    c = dict(case, irregularity=dict(case["irregularity"], seed=int(seed0) + s))
                    f = dict(frag, irregularity=_canonical(c["irregularity"]))
                    gv = dict(gv, **{"irregularity.seed": int(seed0) + s})
                yield _hash_fragments(f, ident), dict(gv), c


def _raise_plain(field, message):
    raise ValueError(f"{field}: {message}")


def load_study(path, limits=None) -> Study:
    """Parse and validate a study file; raise :class:`StudyError` before anything runs.

    Reading (``pipeline/load.py``: size, encoding, YAML depth and aliases) and checking
    (``pipeline/validate.py``: schema, resolution, physics, the :class:`~.limits.Limits`) are
    bounded whatever the input; ``limits`` overrides the defaults of :mod:`.limits`."""
    from .limits import DEFAULT
    from .load import load_with_lines, read_text
    from .validate import validate

    limits = DEFAULT if limits is None else limits
    path = Path(path)
    text = read_text(path, limits)
    data, lines = load_with_lines(text, path, limits)
    return Study(**validate(path, data, lines, text, limits))


def validate_case(case: dict, err, base_dir=None):
    """Build the models of a case; a core :class:`~vbi_study._validate.InputError` becomes a
    study error on its field (structured: no message parsing)."""
    from .validate import build_case

    build_case(case, err, base_dir)
