"""Figures of a replay: target and fingertip over time, and the tracking error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from snntd3_jax.imu.replay import ReplayResult


def plot_replay(result: ReplayResult, path=None, *, title: str | None = None) -> Figure:
    """A figure of ``result``: x, y, z of target (dashed) and fingertip, and the error in mm.

    Holds are shaded, green when reached and red when not; the success radius is drawn on
    the error panel. Built on the Agg canvas (no display needed, no pyplot state); saved to
    ``path`` when given (the format follows the suffix).
    """
    s = result.series
    fig = Figure(figsize=(11, 6.5), constrained_layout=True)
    FigureCanvasAgg(fig)
    ax_pos, ax_err = fig.subplots(2, 1, sharex=True, height_ratios=(3, 2))
    for trial in result.per_trial:
        color = "tab:green" if trial.reached else "tab:red"
        for ax in (ax_pos, ax_err):
            ax.axvspan(trial.start_s, trial.end_s, color=color, alpha=0.12, lw=0)
    for i, (name, color) in enumerate(zip("xyz", ("tab:blue", "tab:orange", "tab:purple"))):
        ax_pos.plot(s.t, s.target[:, i], "--", color=color, lw=1.0, label=f"target {name}")
        ax_pos.plot(s.t, s.fingertip[:, i], "-", color=color, lw=1.2, label=f"fingertip {name}")
    ax_pos.set_ylabel("position (m)")
    ax_pos.legend(ncol=3, fontsize=8, loc="upper right")
    err_mm = 1e3 * s.error
    ax_err.semilogy(s.t, np.maximum(err_mm, 1e-2), color="k", lw=0.8)
    ax_err.axhline(
        1e3 * result.success_radius_m, color="tab:red", lw=1.0, ls=":", label=f"{1e3 * result.success_radius_m:g} mm"
    )
    ax_err.set_ylabel("tracking error (mm)")
    ax_err.set_xlabel("time (s)")
    ax_err.legend(fontsize=8, loc="upper right")
    head = title or "IMU replay"
    fig.suptitle(
        f"{head}: {result.trials} trials, reached {result.success_rate:.0%}, held {result.held_rate:.0%}, "
        f"error median {result.tracking_error_mm_median:.1f} mm (holds {result.hold_tracking_error_mm_median:.1f} mm)",
        fontsize=10,
    )
    if path is not None:
        fig.savefig(Path(path), dpi=110)
    return fig
