"""Study-level handling of random track irregularity (``irregularity: {kind: random, ...}``)."""

from __future__ import annotations

from ..track import FRA_BAND, GERMAN_BAND, RandomProfile, TrackSpectrum

SPECTRA = ("fra", "german-low", "german-high")


def resolve_random(irr: dict, err) -> dict:
    """Fill the defaults of a random profile: band = the spectrum's range, 1000 components, seed 0."""
    spectrum = irr.get("spectrum")
    if spectrum not in SPECTRA:
        err("irregularity.spectrum", f"expected one of {', '.join(SPECTRA)}, got {spectrum!r}")
    if spectrum == "fra" and irr.get("class") not in range(1, 7):
        err("irregularity.class", f"FRA track classes are 1..6, got {irr.get('class')!r}")
    if spectrum != "fra" and "class" in irr:
        err("irregularity.class", "only the fra spectrum has classes")
    out = dict(irr)
    out.setdefault("band", list(FRA_BAND if spectrum == "fra" else GERMAN_BAND))
    band = out["band"]
    if not (isinstance(band, list) and len(band) == 2 and all(isinstance(b, (int, float)) for b in band)):
        err("irregularity.band", f"expected [shortest, longest] wavelength in m, got {band!r}")
    out.setdefault("components", 1000)
    out.setdefault("seed", 0)
    return out


def build_random(spec: dict, x0: float, x1: float, cost: float):
    """The profile; sampled on a fine grid (step = shortest wavelength / 40) when the exact sum
    over ``cost`` = steps x axles x components evaluations would be slow."""
    profile = RandomProfile(TrackSpectrum(spec["spectrum"], spec.get("class")), tuple(spec["band"]),
                            int(spec["components"]), int(spec["seed"]))
    if cost > 5e7:
        return profile.sampled(x0, x1, profile.band[0] / 40.0)
    return profile
