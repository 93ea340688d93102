"""Run identity: the one function that names a run (:func:`run_id`), and the canonical text it
hashes.  A run id decides whether a stored run is reused, so every id of the pipeline comes from
here (:func:`run_id` for one case, :func:`hash_fragments` over cached :func:`canonical` texts for
the expansion, which is the same text)."""

from __future__ import annotations

import hashlib
import json
import math

import numpy as np

from .schema import is_number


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

    return canonical({"histories": bool(histories), "model_version": MODEL_VERSION})


def hash_fragments(frag: dict, ident: str) -> str:
    """The run id of a case given as the :func:`canonical` text of each top-level key."""
    return fragment_hasher(tuple(frag), ident)(frag)


def fragment_hasher(keys, ident: str):
    """:func:`hash_fragments` for cases whose top-level keys are ``keys`` (the expansion's: every
    run of a study has the same), with the key order and the text around the fragments worked
    out once: ``hasher(frag) == hash_fragments(frag, ident)``."""
    order = sorted(keys)
    heads = [f'"{k}":' for k in order]
    tail = f',"~identity":{ident}' + "}"
    sha = hashlib.sha256

    def hasher(frag: dict) -> str:
        if len(frag) != len(order):
            return fragment_hasher(tuple(frag), ident)(frag)
        text = "{" + ",".join([h + frag[k] for h, k in zip(heads, order)]) + tail
        return sha(text.encode()).hexdigest()[:16]

    return hasher


def run_id(case: dict, histories: bool = False) -> str:
    """Run identity (16 hex digits): hash of the resolved case (input files by content), whether
    histories are recorded, and the model version.  Equal to the ids the expansion (:mod:`.expand`) yields."""
    return hash_fragments({k: canonical(v) for k, v in case.items()}, identity_fragment(histories))


def canonical(x) -> str:
    """The canonical text of a value in the run id: compact JSON of :func:`normalise` (a finite
    number is written by ``float.__repr__`` directly, as the JSON encoder writes it)."""
    if type(x) is float or (type(x) is int and abs(x) < 2**53):
        f = float(x)
        if math.isfinite(f):
            return repr(f)
    return json.dumps(normalise(x), sort_keys=True, separators=(",", ":"))
