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
    fig.tight_layout()
    output = Path(output or Path(result) / f"histories-{df['run_id'].iloc[0]}.png")
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=110)
    plt.close(fig)
    return output


def metric_curves(result, x, metrics, hue=None, output=None, limits=None, marks=None):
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
        for value, text in (limits or {}).get(m, []):
            ax.axhline(value, color="r", ls="--", lw=1)
            ax.annotate(text, (0.01, value), xycoords=("axes fraction", "data"), fontsize=7, color="r")
        for xv in (marks or []):
            ax.axvline(xv, color="k", ls=":", lw=0.8)
        ax.set_ylabel(m, fontsize=8)
        ax.grid(alpha=0.3)
    if hue:
        axes[0].legend(fontsize=7, ncol=2)
    axes[-1].set_xlabel(x)
    fig.tight_layout()
    output = Path(output or Path(result) / f"curves-{x}.png")
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=110)
    plt.close(fig)
    return output
