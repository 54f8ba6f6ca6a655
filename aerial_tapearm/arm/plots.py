"""Plots of the arm's mechanics: the moment-rotation curves of the tape pair (the paper's Fig. 3e)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from aerial_tapearm.arm.spec import ArmSpec
from aerial_tapearm.arm.tape import fold_moment_pair_nm, moment_pinched_nm, moment_unpinched_nm

# The paper's measured moments at 60 deg (Sec. III-A), N m.
PAPER_MOMENT_60DEG_UNPINCHED_NM = 0.654
PAPER_MOMENT_60DEG_PINCHED_NM = 0.055


def plot_moment_curves(spec: ArmSpec, path: str | Path, max_angle_deg: float = 75.0) -> Path:
    """Write the moment-rotation curves, pinched vs unpinched, with the paper's 60 deg points, as a PNG.

    Args:
        spec: The arm spec.
        path: The PNG to write.
        max_angle_deg: Largest rotation plotted, deg (both signs are plotted).

    Returns:
        The path written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    deg = np.linspace(-max_angle_deg, max_angle_deg, 1201)
    rad = np.radians(deg)
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    ax.plot(deg, moment_unpinched_nm(spec.tape, rad), label="unpinched pair (model)", color="tab:purple")
    ax.plot(deg, moment_pinched_nm(spec.tape, rad), label="pinched pair (model)", color="tab:green")
    fold = fold_moment_pair_nm(spec.tape)
    ax.axhline(fold, color="tab:purple", ls=":", lw=0.8, label=f"fold moment 2Dα = {fold:.3f} N·m")
    ax.axhline(-fold, color="tab:purple", ls=":", lw=0.8)
    ax.plot([60, -60], [PAPER_MOMENT_60DEG_UNPINCHED_NM, -PAPER_MOMENT_60DEG_UNPINCHED_NM], "o", color="tab:purple", mfc="none", label="paper, unpinched at ±60°")
    ax.plot([60, -60], [PAPER_MOMENT_60DEG_PINCHED_NM, -PAPER_MOMENT_60DEG_PINCHED_NM], "s", color="tab:green", mfc="none", label="paper, pinched at ±60°")
    lim = spec.geometry.hinge_limit_deg
    ax.axvspan(-lim, lim, color="0.93", zorder=0, label=f"hinge range ±{lim:g}°")
    ax.set_xlabel("bending angle (deg)")
    ax.set_ylabel("moment (N·m)")
    ax.set_title("Back-to-back tapes: moment vs bending angle")
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(alpha=0.3)
    return save_figure(fig, path)


def save_figure(fig: Any, path: str | Path) -> Path:
    """Lay out a matplotlib figure, write it as a PNG (creating its folder) and close it; returns the path."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out


def moment_at_deg(spec: ArmSpec, angle_deg: float) -> tuple[float, float]:
    """(pinched, unpinched) moments at a bending angle in degrees, N m."""
    r = math.radians(angle_deg)
    return float(moment_pinched_nm(spec.tape, r)), float(moment_unpinched_nm(spec.tape, r))
