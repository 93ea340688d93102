"""Figures from stored results only (PNG): time histories and metric-vs-parameter curves."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq

from .store import Store

LABELS = {
    "bridge_mid_disp": ("Midspan deflection", "m"), "bridge_mid_acc": ("Midspan acceleration", "m/s$^2$"),
    "bridge_mid_moment": ("Midspan bending moment", "N m"), "car_disp": ("Car-body displacement", "m"),
    "car_acc": ("Car-body acceleration", "m/s$^2$"), "contact_force_w1": ("Contact force, wheelset 1", "N"),
}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, output, dpi=110):
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(output, dpi=dpi)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return output


def read_histories(result, run_id=None) -> pd.DataFrame:
    store = Store(Path(result))
    if not store.histories_dir.exists():
        raise ValueError(f"{result}: no stored histories (set 'histories: true' in the study)")
    filters = [("run_id", "==", run_id)] if run_id else None
    df = pq.read_table(store.histories_dir, filters=filters).to_pandas()
    if df.empty:
        raise ValueError(f"{result}: no histories for run {run_id!r}")
    if run_id is None:
        df = df[df["run_id"] == df["run_id"].iloc[0]]
    return df


def histories(result, run_id, channels, output=None, title=None):
    df = read_histories(result, run_id)
    plt = _plt()
    fig, axes = plt.subplots(len(channels), 1, figsize=(7, 2.2 * len(channels)), sharex=True)
    axes = [axes] if len(channels) == 1 else axes
    for ax, ch in zip(axes, channels):
        if ch not in df.columns:
            raise ValueError(f"no history channel {ch!r}; have {', '.join(c for c in df.columns if c not in ('run_id', 't'))}")
        name, unit = LABELS.get(ch, (ch, ""))
        ax.plot(df["t"], df[ch], lw=1.2)
        ax.set_ylabel(f"{name}\n[{unit}]", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t [s] (downward positive)")
    fig.suptitle(title or f"{Path(result).name} run {df['run_id'].iloc[0]}", fontsize=9)
    return _save(fig, output or Path(result) / f"histories-{df['run_id'].iloc[0]}.png")


def metric_curves(result, x, metrics, hue=None, output=None):
    df = Store(Path(result)).read_summary()
    df = df[df["status"] == "ok"]
    if df.empty:
        raise ValueError(f"{result}: no successful runs stored")
    for c in [x] + list(metrics) + ([hue] if hue else []):
        if c not in df.columns:
            raise ValueError(f"no column {c!r} in {result}")
    plt = _plt()
    fig, axes = plt.subplots(len(metrics), 1, figsize=(7, 2.4 * len(metrics)), sharex=True)
    axes = [axes] if len(metrics) == 1 else axes
    groups = df.groupby(hue) if hue else [(None, df)]
    for ax, m in zip(axes, metrics):
        for key, g in groups:
            g = g.sort_values(x)
            ax.plot(g[x], g[m], lw=1.2, label=None if key is None else f"{hue}={key}")
        ax.set_ylabel(m, fontsize=8)
        ax.grid(alpha=0.3)
    if hue:
        axes[0].legend(fontsize=7, ncol=2)
    axes[-1].set_xlabel(x)
    return _save(fig, output or Path(result) / f"curves-{x}.png")


ENVELOPE_METRICS_TEXT = "bridge_mid_disp_max,bridge_mid_acc_max,bridge_mid_moment_max,daf_disp,car_acc_max_all"


def envelopes(result, metrics, output=None, title=None):
    """Each metric against speed, one curve per sweep (grid columns other than speed and seed;
    across seeds the mean), with the EN 1990 limit lines and predicted resonance speeds."""
    from .. import design
    from .sweeps import _groups, first_frequency, group_columns, regular_spacing, _vehicle_from_row

    store = Store(Path(result))
    df = store.read_summary()
    df = df[df["status"] == "ok"]
    if df.empty or "speed" not in df:
        raise ValueError(f"{result}: no successful speed sweep stored")
    manifest = store.read_manifest()
    cols = group_columns(manifest.get("grid_keys", []))
    metrics = [m for m in metrics if m in df.columns and df[m].notna().any()]
    plt = _plt()
    fig, axes = plt.subplots(len(metrics), 1, figsize=(8, 2.3 * len(metrics)), sharex=True)
    axes = [axes] if len(metrics) == 1 else axes
    curves = list(_groups(df, cols))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ci, (key, raw) in enumerate(curves):
        first = raw.iloc[0]
        g = raw.groupby("speed", as_index=False).mean(numeric_only=True).sort_values("speed")
        label = ", ".join(f"{c}={k}" for c, k in zip(cols, key)) or None
        color = colors[ci % len(colors)]
        vehicle = _vehicle_from_row(first, manifest.get("base_case", {}))
        d = regular_spacing(vehicle) if vehicle else None
        bridge = {k[7:]: first[k] for k in first.index if k in ("bridge_span", "bridge_E", "bridge_I", "bridge_mass")}
        marks = []
        if d and len(bridge) == 4:
            marks = [v for _, v in design.resonance_speeds(first_frequency(bridge), d, g["speed"].max())
                     if v >= g["speed"].min()]
        for ax, m in zip(axes, metrics):
            ax.plot(g["speed"], g[m], lw=1.0, color=color, label=label if ax is axes[0] else None)
            for v in marks:
                ax.axvline(v, color=color, ls=":", lw=0.8)
    for ax, m in zip(axes, metrics):
        if m == "bridge_mid_acc_max":
            for track, lim in design.DECK_ACCELERATION_LIMIT.items():
                ax.axhline(lim, color="r", ls="--", lw=0.9)
                ax.annotate(f"{lim} m/s2 ({track})", (0.01, lim), xycoords=("axes fraction", "data"),
                            fontsize=7, color="r", va="bottom")
        if m in ("car_acc_max_all", "car_acc_max"):
            for name, lim in design.COMFORT_LEVELS:
                ax.axhline(lim, color="darkorange", ls="--", lw=0.8)
                ax.annotate(f"{lim} m/s2 ({name})", (0.01, lim), xycoords=("axes fraction", "data"),
                            fontsize=7, color="darkorange", va="bottom")
        ax.set_ylabel(m, fontsize=8)
        ax.grid(alpha=0.3)
    if len(curves) > 1:
        axes[0].legend(fontsize=6, ncol=3)
    axes[-1].set_xlabel("speed [m/s] (dotted: predicted resonance speeds v = n0 d / i)")
    fig.suptitle(title or f"{Path(result).name}: envelopes against speed", fontsize=9)
    return _save(fig, output or Path(result) / "envelopes.png", dpi=100)
