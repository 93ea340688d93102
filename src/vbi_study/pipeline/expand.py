"""Expand a validated study into its runs: run ids, grid columns and resolved cases.

Stage three of the pipeline (load -> validate -> **expand** -> execute -> store -> report).
"""

from __future__ import annotations

from dataclasses import dataclass

from .study import Study


@dataclass(frozen=True)
class Expansion:
    """The runs of a study in grid order (duplicates of an earlier run dropped)."""

    study: Study
    run_ids: tuple

    def __len__(self):
        return len(self.run_ids)


def expand(study: Study) -> Expansion:
    seen: dict = {}
    for rid, _gv, _case in study.cases():
        seen.setdefault(rid, None)
    return Expansion(study=study, run_ids=tuple(seen))
