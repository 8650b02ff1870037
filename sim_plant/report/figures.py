"""The report's figures (matplotlib, Agg backend): MR solid, passive dashed, as in the paper.

Each function takes traces or arrays and writes one PNG; nothing is computed here that the
tables do not also show. Every curve stays visible where curves coincide (the offline curve of
the sweep is drawn dashed with markers above the MR line), and every shaded band is in a legend.
"""

from __future__ import annotations

from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

DPI = 100
MR_STYLE: dict[str, Any] = dict(color="tab:blue", lw=1.3, label="MR, skyhook (firmware over CAN)", zorder=2)
PASSIVE_STYLE: dict[str, Any] = dict(color="0.25", lw=1.1, ls="--", label="passive", zorder=1)
#: above the MR line, dashed, with open markers: it lies on the MR line almost everywhere
OFFLINE_STYLE: dict[str, Any] = dict(
    color="tab:orange",
    lw=1.2,
    ls=(0, (5, 3)),
    marker="x",
    ms=3.5,
    markevery=2,
    label="MR, same law offline (no bus)",
    zorder=3,
)
#: the bands the random-road table averages the PSDs over (cases.BANDS_HZ)
PSD_BANDS = (
    ((0.5, 2.0), dict(color="tab:green", alpha=0.10), "0.5-2 Hz: body modes (table: mean PSD)"),
    ((2.0, 8.0), dict(color="tab:red", alpha=0.07), "2-8 Hz: between body and wheel hop (table: mean PSD)"),
)
LABELS = {
    "a_g": "a_g (m/s²)",
    "a_u1": "a_u1 (m/s²)",
    "a_theta": "a_θ (rad/s²)",
    "a_phi": "a_φ (rad/s²)",
    "F_t1": "F_t1 (N)",
}
PSD_LABELS = {
    "a_g": "PSD a_g ((m/s²)²/Hz)",
    "a_theta": "PSD a_θ ((rad/s²)²/Hz)",
    "a_phi": "PSD a_φ ((rad/s²)²/Hz)",
    "F_t1": "PSD F_t1 (N²/Hz)",
}


def _save(fig, path: str) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def time_traces(
    path: str,
    title: str,
    passive: Any,
    mr: Any,
    names: Any,
    window_s: tuple[float, float] | None = None,
    onset_s: float | None = None,
) -> None:
    """One panel per signal against time, over ``window_s`` (default the whole run); ``onset_s``
    marks the start of the input with a dotted line."""
    fig, axes = plt.subplots(len(names), 1, figsize=(8, 2.1 * len(names) + 0.6), sharex=True, squeeze=False)
    for ax, n in zip(axes[:, 0], names):
        for tr, style in ((passive, PASSIVE_STYLE), (mr, MR_STYLE)):
            keep = (
                np.ones(len(tr.t), bool)
                if window_s is None
                else (tr.t >= window_s[0]) & (tr.t <= window_s[1])
            )
            ax.plot(tr.t[keep], tr[n][keep], **style)
        if onset_s is not None:
            ax.axvline(onset_s, color="0.5", lw=0.8, ls=":", label=f"input onset ({onset_s:g} s)")
        ax.set_ylabel(LABELS.get(n, n))
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[0, 0].set_title(title, fontsize=10)
    axes[-1, 0].set_xlabel("time t (s)")
    _save(fig, path)


def sweep(path: str, freqs: Any, mr: Any, passive_dense: Any, offline_dense: Any, title: str) -> None:
    """T_ag and DLC_1 against frequency (log axis): MR points, passive and offline curves."""
    fig, axes = plt.subplots(2, 1, figsize=(8, 6.4), sharex=True)
    for ax, q, ylabel in (
        (axes[0], "T_ag", "T_ag = RMS(a_g)/RMS(a_r) (-)"),
        (axes[1], "DLC_1", "DLC_1 = RMS(F_t1)/static load (-)"),
    ):
        ax.plot(passive_dense["f_hz"], passive_dense[q], **PASSIVE_STYLE)
        ax.plot(offline_dense["f_hz"], offline_dense[q], **OFFLINE_STYLE)
        ax.plot(freqs, mr[q], marker="o", ms=4, mfc="none", **MR_STYLE)
        ax.set_xscale("log")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8)
    axes[0].set_title(title, fontsize=10)
    axes[1].set_xlabel("frequency f (Hz)")
    _save(fig, path)


def psds(path: str, title: str, psd_passive: Any, psd_mr: Any, names: Any, f_max_hz: float = 30.0) -> None:
    """Welch PSDs, log-log, one panel per signal (2 x 2), the table's bands shaded."""
    fig, axes = plt.subplots(2, 2, figsize=(9, 6.4))
    for ax, n in zip(axes.ravel(), names):
        for d, style in ((psd_passive, PASSIVE_STYLE), (psd_mr, MR_STYLE)):
            f = d["f_hz"]
            keep = (f > 0) & (f <= f_max_hz)
            ax.loglog(f[keep], d[n][keep], **style)
        for (lo, hi), style, label in PSD_BANDS:
            ax.axvspan(lo, hi, label=label, **style)
        ax.set_ylabel(PSD_LABELS.get(n, n))
        ax.set_xlabel("frequency f (Hz)")
        ax.grid(alpha=0.3, which="both")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.suptitle(title, fontsize=10)
    fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return
    _save(fig, path)
