"""The model version: part of every run's identity.

``MODEL_VERSION`` names the physics that produces a stored result.  **Bump it whenever a change
can alter any number a run stores** -- the equations, the kernel, the integrators, the metric
definitions (where and when peaks are taken), defaults that enter a resolved case, the profile
generators -- and only then: a bump makes every stored run of every study stale, so the next
``vbi-study run`` computes them again (the old rows stay on disk as another version's rows).
Refactors, faster code that gives identical numbers, and pipeline changes do not bump it.

Format: ``"<year>.<month>.<n>"`` of the change that last altered results.
"""

MODEL_VERSION = "2026.12.1"
