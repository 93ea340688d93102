"""Study files: safe YAML loading, validation with file/line/field errors, grid expansion, hashing.

A study is a base case plus an optional ``grid``.  Grid keys are dotted paths into the study
(``solver.modes``, ``speed``, ``bridge.damping_ratio``, ``vehicle.mc``, ``irregularity.length``,
or a whole sub-tree such as ``irregularity``); each value is a list, ``{linspace: [a, b, n]}``
or ``{start: a, stop: b, step: h}`` (stop included when it lies on the step).  The special key
``zip`` holds groups of axes varied together.  The runs are the Cartesian product of all axes.
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import presets
from ..bridge import DAMPING_MODELS

NUMBER = "number"
INTEGER = "integer"
STRING = "string"
BOOL = "bool"
LIST = "list"

FREIGHT_KEYS = ("mc", "Jc", "kv", "cv", "mt", "Jt", "mw", "L1", "L2", "Lt")
#: What a car carries; passenger-comfort grades are given for passenger cars only.
SERVICES = ("freight", "passenger")
VEHICLE_KINDS = ("freight-car", "moving-force", "train", "hslm-a", "csv")
IRREGULARITY_KINDS = ("smooth", "cosine-dip", "random", "profile-csv")

#: Allowed keys and their types.  Nested dicts are sub-schemas.
SCHEMA = {
    "name": STRING,
    "description": STRING,
    "vehicle": {"preset": STRING, "kind": STRING, **{k: NUMBER for k in FREIGHT_KEYS},
                "axles": LIST, "cars": LIST, "spacing": "number-or-list", "train": STRING,
                "path": STRING, "count": INTEGER, "service": STRING},
    "bridge": {"preset": STRING, "span": NUMBER, "E": NUMBER, "I": NUMBER, "mass": NUMBER,
               "damping_ratio": NUMBER, "damping_constant": NUMBER, "damping": STRING,
               "type": STRING, "track": STRING, "additional_damping": BOOL,
               "damping_model": STRING, "sections": INTEGER},
    "speed": NUMBER,
    "approach": "number-or-auto",
    "acceleration": NUMBER,
    "irregularity": {"kind": STRING, "depth": NUMBER, "length": NUMBER, "position": NUMBER,
                     "spectrum": STRING, "class": INTEGER, "band": LIST, "components": INTEGER,
                     "seed": INTEGER, "path": STRING},
    "solver": {"method": STRING, "theta": NUMBER, "beta": NUMBER, "gamma": NUMBER, "dt": NUMBER,
               "modes": INTEGER, "tail": "number-or-auto"},
    "gravity": NUMBER,
    "histories": BOOL,
    "seeds": INTEGER,
    "grid": "grid",
    "reference": {"table": STRING, "by": STRING},
    "refine": {"metric": STRING, "peaks": INTEGER, "width": NUMBER, "step": NUMBER},
}

NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


class StudyError(Exception):
    """An invalid study: one line naming the file, line, field and problem."""

    def __init__(self, path, field, message, line=None):
        self.path, self.field, self.line, self.message = str(path), field, line, message
        where = f"{self.path}:{line}" if line else self.path
        super().__init__(f"{where}: {field}: {message}" if field else f"{where}: {message}")


# --- loading: pipeline/load.py -------------------------------------------------------------

from .load import _Loader, _scalar  # noqa: E402,F401  (re-exported for older imports)


# --- type checks --------------------------------------------------------------------------

def _is_number(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _check_type(kind, value, err, field):
    if _is_number(value) and isinstance(value, int) and kind in (NUMBER, INTEGER, "number-or-auto") \
            and abs(value) > 2**1023:
        err(field, f"is too large for a 64-bit float ({len(str(abs(value)))} digits)")
    if kind == NUMBER and not _is_number(value):
        err(field, f"expected a number, got {value!r}")
    if kind == NUMBER and not math.isfinite(value):
        err(field, f"must be finite, got {value!r}")
    if kind == INTEGER and not (_is_number(value) and float(value).is_integer()):
        err(field, f"expected an integer, got {value!r}")
    if kind == STRING and not isinstance(value, str):
        err(field, f"expected a string, got {value!r}")
    if kind == BOOL and not isinstance(value, bool):
        err(field, f"expected true or false, got {value!r}")
    if kind == LIST and not isinstance(value, list):
        err(field, f"expected a list, got {value!r}")
    if kind == "number-or-auto" and not (value == "auto" or value is None or _is_number(value)):
        err(field, f"expected a number or 'auto', got {value!r}")
    if kind == "number-or-auto" and _is_number(value) and not math.isfinite(value):
        err(field, f"must be finite, got {value!r}")
    if kind == "number-or-list" and not (_is_number(value) or (isinstance(value, list) and all(map(_is_number, value)))):
        err(field, f"expected a number or a list of numbers, got {value!r}")


def _unknown(key, allowed, err, field):
    close = difflib.get_close_matches(key, list(allowed), n=1, cutoff=0.6)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    err(field, f"unknown key{hint}")


def _check_mapping(data, schema, err, prefix=""):
    if not isinstance(data, dict):
        err(prefix, f"expected a mapping, got {data!r}")
    for key, value in data.items():
        field = f"{prefix}.{key}" if prefix else key
        if key not in schema:
            _unknown(key, schema, err, field)
        kind = schema[key]
        if isinstance(kind, dict):
            _check_mapping(value, kind, err, field)
        elif kind != "grid":
            _check_type(kind, value, err, field)


def schema_at(path: str):
    """The schema entry a dotted path names, or None."""
    node = SCHEMA
    for part in path.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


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


def set_path(data: dict, path: str, value):
    parts = path.split(".")
    node = data
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = copy.deepcopy(value)


# --- normalisation and hashing ------------------------------------------------------------

def normalise(x):
    """Canonical form for hashing: numbers as floats (1 == 1.0, 1e-3 == 0.001), sorted keys."""
    if isinstance(x, bool) or x is None or isinstance(x, str):
        return x
    if _is_number(x) or isinstance(x, np.number):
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


# --- input files ----------------------------------------------------------------------------

def input_file(path: str, base, err, field) -> tuple[Path, str]:
    """Resolve ``path`` (as written in the study) against the study file's folder ``base``; it
    must be a regular readable file (a FIFO or device is refused without opening it).  Returns
    the resolved path and the SHA-256 of its contents."""
    import os
    import stat

    p = Path(path).expanduser()
    if not p.is_absolute() and base is not None:
        p = Path(base) / p
    try:
        st = os.stat(p)
    except OSError as exc:
        err(field, f"cannot read {path!r} ({p}): {exc.strerror}")
    if not stat.S_ISREG(st.st_mode):
        err(field, f"{path!r} ({p}) is not a regular file")
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK)
        with os.fdopen(fd, "rb") as f:
            digest = hashlib.sha256(f.read()).hexdigest()
    except OSError as exc:
        err(field, f"cannot read {path!r} ({p}): {exc.strerror}")
    return p, digest


# --- resolution: presets and defaults ------------------------------------------------------

def resolve_vehicle(spec: dict, err, field="vehicle", base=None) -> dict:
    spec = dict(spec)
    if "preset" in spec:
        name = spec.pop("preset")
        if name not in presets.VEHICLE_PRESETS:
            close = difflib.get_close_matches(str(name), list(presets.VEHICLE_PRESETS), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            err(f"{field}.preset", f"unknown vehicle preset {name!r}{hint}")
        car = presets.VEHICLE_PRESETS[name]
        base = {"kind": "freight-car", **{k: getattr(car, k) for k in FREIGHT_KEYS}}
        if spec.get("kind", "freight-car") != "freight-car":
            err(f"{field}.kind", "a preset is a freight car; drop 'kind' or the preset")
        spec.pop("kind", None)
        base.update(spec)
        spec = base
    kind = spec.get("kind", "freight-car")
    if kind not in VEHICLE_KINDS:
        close = difflib.get_close_matches(str(kind), VEHICLE_KINDS, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        err(f"{field}.kind", f"unknown vehicle kind {kind!r}{hint}")
    spec["kind"] = kind
    allowed = {"freight-car": set(FREIGHT_KEYS) | {"kind", "count", "service"},
               "moving-force": {"kind", "axles", "count"},
               "train": {"kind", "cars", "spacing", "count"},
               "hslm-a": {"kind", "train"},
               "csv": {"kind", "path"}}[kind]
    for k in spec:
        if k not in allowed:
            _unknown(k, allowed, err, f"{field}.{k}")
    if kind == "freight-car":
        missing = [k for k in FREIGHT_KEYS if k not in spec]
        if missing:
            err(f"{field}.{missing[0]}", "missing (give all of mc, Jc, kv, cv, mt, Jt, mw, L1, L2, Lt or a preset)")
    elif kind == "moving-force":
        axles = spec.get("axles")
        if not isinstance(axles, list) or not axles:
            err(f"{field}.axles", "expected a non-empty list of {offset, load}")
        for i, a in enumerate(axles):
            if not isinstance(a, dict) or set(a) != {"offset", "load"} or not all(map(_is_number, a.values())):
                err(f"{field}.axles[{i}]", "expected {offset: number, load: number}")
    elif kind == "train":
        if "cars" not in spec and "count" in spec:  # K of the paper's cars by default
            spec["cars"] = [{"preset": "lou-zeng-2007", "count": spec["count"]}]
        spec.pop("count", None)
        cars = spec.get("cars")
        if not isinstance(cars, list) or not cars:
            err(f"{field}.cars", "expected a non-empty list of vehicles")
        out = []
        for i, c in enumerate(cars):
            if not isinstance(c, dict):
                err(f"{field}.cars[{i}]", "expected a vehicle mapping")
            c = dict(c)
            count = c.pop("count", 1)
            if not (_is_number(count) and float(count).is_integer() and count >= 1):
                err(f"{field}.cars[{i}].count", f"expected a positive integer, got {count!r}")
            resolved = resolve_vehicle(c, err, f"{field}.cars[{i}]", base)
            if resolved["kind"] == "train":
                err(f"{field}.cars[{i}].kind", "a train cannot contain a train")
            out.extend([resolved] * int(count))
        spec["cars"] = out
        if "spacing" not in spec:
            err(f"{field}.spacing", "missing (gap from one vehicle's last axle to the next one's first) [m]")
    if kind == "freight-car" and spec.get("service", "freight") not in SERVICES:
        err(f"{field}.service", f"expected one of {', '.join(SERVICES)}, got {spec['service']!r}")
    elif kind == "hslm-a":
        if not isinstance(spec.get("train"), str):
            err(f"{field}.train", "expected the train name A1..A10")
    elif kind == "csv":
        if not isinstance(spec.get("path"), str):
            err(f"{field}.path", "expected the path of a CSV of axle offsets and loads")
        # the path stays as written (ids do not depend on where the checkout lives); the
        # contents enter the run id through their hash
        spec["sha256"] = input_file(spec["path"], base, err, f"{field}.path")[1]
    return spec


def resolve_bridge(spec: dict, err) -> dict:
    spec = dict(spec)
    user_ratio = "damping_ratio" in spec
    if "preset" in spec:
        name = spec.pop("preset")
        if name not in presets.BRIDGE_PRESETS:
            close = difflib.get_close_matches(str(name), list(presets.BRIDGE_PRESETS), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            err("bridge.preset", f"unknown bridge preset {name!r}{hint}")
        b = presets.BRIDGE_PRESETS[name]
        base = {"span": b.span, "E": b.E, "I": b.I, "mass": b.mass, "damping_ratio": b.damping_ratio}
        base.update(spec)
        spec = base
    for k in ("span", "E", "I", "mass"):
        if k not in spec:
            err(f"bridge.{k}", "missing")
    if "damping" in spec:
        from ..design import DAMPING_TABLE_6_6, additional_damping, damping_ratio_table_6_6

        if spec["damping"] != "en1991-table-6.6":
            err("bridge.damping", f"the only damping rule is 'en1991-table-6.6', got {spec['damping']!r}")
        if user_ratio:
            err("bridge.damping_ratio", "give either damping_ratio or damping: en1991-table-6.6")
        kind = spec.get("type")
        if kind not in DAMPING_TABLE_6_6:
            close = difflib.get_close_matches(str(kind), list(DAMPING_TABLE_6_6), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            err("bridge.type", f"expected one of {', '.join(DAMPING_TABLE_6_6)}, got {kind!r}{hint}")
        if not (_is_number(spec["span"]) and spec["span"] > 0):
            err("bridge.span", f"must be positive, got {spec['span']!r}")
        z = damping_ratio_table_6_6(spec["span"], kind)
        if spec.get("additional_damping"):
            z += additional_damping(spec["span"])
        spec["damping_ratio"] = z
    elif "type" in spec or "additional_damping" in spec:
        err("bridge.type", "needs damping: en1991-table-6.6")
    if spec.get("track", "ballasted") not in ("ballasted", "direct-fastened"):
        err("bridge.track", f"expected ballasted or direct-fastened, got {spec['track']!r}")
    spec.setdefault("track", "ballasted")
    spec.setdefault("damping_ratio", 0.0)
    spec.setdefault("damping_constant", 0.0)
    # a design-code damping ratio is a modal one; the paper's Rayleigh fit stays the default otherwise
    spec.setdefault("damping_model", "modal" if "damping" in spec else "rayleigh")
    if spec["damping_model"] not in DAMPING_MODELS:
        close = difflib.get_close_matches(str(spec["damping_model"]), DAMPING_MODELS, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        err("bridge.damping_model", f"expected one of {', '.join(DAMPING_MODELS)}, got "
                                    f"{spec['damping_model']!r}{hint}")
    sections = spec.setdefault("sections", None)
    if sections is not None and (sections < 1 or int(sections) % 2 == 0):
        err("bridge.sections", f"must be an odd number >= 1 (the midspan is one of them), got {sections!r}")
    return spec


def resolve_irregularity(raw_irr, span, err, base=None) -> dict:
    irr = dict(raw_irr if raw_irr is not None else {"kind": "smooth"})
    kind = irr.setdefault("kind", "smooth")
    if kind not in IRREGULARITY_KINDS:
        close = difflib.get_close_matches(str(kind), IRREGULARITY_KINDS, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        err("irregularity.kind", f"unknown irregularity kind {kind!r}{hint}")
    allowed = {"smooth": {"kind"}, "cosine-dip": {"kind", "depth", "length", "position"},
               "random": {"kind", "spectrum", "class", "band", "components", "seed"},
               "profile-csv": {"kind", "path"}}[kind]
    for k in irr:
        if k not in allowed:
            _unknown(k, allowed, err, f"irregularity.{k}")
    if kind == "cosine-dip":
        for k in ("depth", "length"):
            if k not in irr:
                err(f"irregularity.{k}", "missing")
        irr.setdefault("position", span / 2)
    if kind == "random":
        from .randomtrack import resolve_random

        irr = resolve_random(irr, err)
    if kind == "profile-csv":
        if not isinstance(irr.get("path"), str):
            err("irregularity.path", "expected the path of a CSV of x and r")
        irr["sha256"] = input_file(irr["path"], base, err, "irregularity.path")[1]
    return irr


def resolve_solver(raw_solver, err) -> dict:
    solver = {"method": "wilson-theta", "dt": 0.005, "modes": 1, "theta": 1.4, "beta": 0.25,
              "gamma": 0.5, "tail": None}
    solver.update(raw_solver or {})
    if solver["tail"] == "auto":  # None: TAIL_PERIODS periods of the first bridge mode
        solver["tail"] = None
    if solver["method"] not in ("wilson-theta", "newmark"):
        close = difflib.get_close_matches(str(solver["method"]), ["wilson-theta", "newmark"], n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        err("solver.method", f"unknown method {solver['method']!r}{hint}")
    solver["modes"] = int(solver["modes"])
    return solver


SECTIONS = ("vehicle", "bridge", "irregularity", "solver")


def resolve_section(name, raw: dict, err, span=None, base=None):
    if name == "vehicle":
        return resolve_vehicle(raw["vehicle"], err, base=base)
    if name == "bridge":
        return resolve_bridge(raw["bridge"], err)
    if name == "irregularity":
        return resolve_irregularity(raw.get("irregularity"), span, err, base)
    return resolve_solver(raw.get("solver"), err)


def resolve_case(raw: dict, err, base=None) -> dict:
    """A fully resolved case (presets expanded, defaults filled): what is hashed and run."""
    for k in ("vehicle", "bridge", "speed"):
        if k not in raw:
            err(k, "missing")
    case = {"vehicle": resolve_section("vehicle", raw, err, base=base),
            "bridge": resolve_section("bridge", raw, err),
            "speed": raw["speed"], "acceleration": raw.get("acceleration", 0.0),
            "gravity": raw.get("gravity", 9.81),
            # None: the default approach (vbi_study.simulation.default_approach)
            "approach": None if raw.get("approach", "auto") == "auto" else raw["approach"]}
    case["irregularity"] = resolve_section("irregularity", raw, err, case["bridge"]["span"], base)
    case["solver"] = resolve_section("solver", raw, err)
    return case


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
    return validate(path, data, lines, text, limits)


def validate_case(case: dict, err, base_dir=None):
    """Build the models of a case; a core :class:`~vbi_study._validate.InputError` becomes a
    study error on its field (structured: no message parsing)."""
    from .validate import build_case

    build_case(case, err, base_dir)
