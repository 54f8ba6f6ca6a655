"""The arm's workspace: reachable set, minimum-|theta| map and family size on a grid (the paper's Fig. 4b)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from aerial_tapearm.arm.ik import family_l1_range_arrays, min_angle_arrays
from aerial_tapearm.arm.kinematics import KinematicLimits
from aerial_tapearm.arm.plots import save_figure


@dataclass(frozen=True)
class WorkspaceMap:
    """A workspace map on a regular grid in the arm plane.

    Attributes:
        x_m: Grid x coordinates, shape (nx,), m.
        y_m: Grid y coordinates, shape (ny,), m.
        reachable: Shape (ny, nx), True where some configuration reaches the point.
        min_theta_deg: Shape (ny, nx), minimum |theta| that reaches the point, deg (NaN if unreachable).
        family_span_m: Shape (ny, nx), length of the interval of l1 over which the point is reached, m
            (how many configurations reach it; NaN if unreachable).
        limits: The limits used.
    """

    x_m: NDArray[np.float64]
    y_m: NDArray[np.float64]
    reachable: NDArray[np.bool_]
    min_theta_deg: NDArray[np.float64]
    family_span_m: NDArray[np.float64]
    limits: KinematicLimits

    @property
    def reachable_area_m2(self) -> float:
        """Area of the reachable set, m^2 (cell count times cell area)."""
        dx = (self.x_m[-1] - self.x_m[0]) / max(len(self.x_m) - 1, 1)
        dy = (self.y_m[-1] - self.y_m[0]) / max(len(self.y_m) - 1, 1)
        return float(self.reachable.sum() * dx * dy)


def compute_workspace(limits: KinematicLimits, nx: int = 400, ny: int = 400) -> WorkspaceMap:
    """Workspace map over x in [-L, L], y in [0, L] (L = limits.length_max_m).

    Args:
        limits: The limits (set ``length_max_m`` to 2.0 for the paper's Fig. 4b).
        nx, ny: Grid size.

    Returns:
        The map.
    """
    L = limits.length_max_m
    x = np.linspace(-L, L, nx)
    y = np.linspace(0.0, L, ny)
    X, Y = np.meshgrid(x, y)
    _, _, theta, ok_min = min_angle_arrays(X, Y, limits)
    lo, hi, ok_fam = family_l1_range_arrays(X, Y, limits)
    ok = ok_min & ok_fam
    min_deg = np.where(ok, np.degrees(np.abs(theta)), np.nan)
    span = np.where(ok, hi - lo, np.nan)
    return WorkspaceMap(x, y, ok, min_deg, span, limits)


def plot_workspace(ws: WorkspaceMap, path: str | Path, title: str | None = None) -> Path:
    """Write the workspace map as a PNG: family size shaded, minimum-|theta| contours (deg), base at the top.

    Args:
        ws: The map.
        path: The PNG to write.
        title: Optional title.

    Returns:
        The path written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.6), dpi=120)
    shade = ax.pcolormesh(ws.x_m, ws.y_m, np.ma.masked_invalid(ws.family_span_m), cmap="Greys", shading="auto", vmin=0.0)
    levels = [1, 5, 10, 20, 30, 40, 50, 54]
    cs = ax.contour(ws.x_m, ws.y_m, np.ma.masked_invalid(ws.min_theta_deg), levels=levels, cmap="viridis", linewidths=1.0)
    ax.clabel(cs, fmt="%g°", fontsize=7)
    lim = math.degrees(ws.limits.theta_max_rad)
    r = ws.limits.length_max_m
    for sgn in (-1, 1):
        ax.plot([0, sgn * r * math.sin(math.radians(lim))], [0, r * math.cos(math.radians(lim))], "r--", lw=0.8)
    ax.plot([0], [0], "ks", ms=6)
    ax.set_aspect("equal")
    ax.invert_yaxis()
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y, along the undeflected arm (m)")
    ax.set_title(title or f"Workspace, max length {r:g} m: min |θ| contours, shading = l1 range of the family (m)")
    ax.title.set_fontsize(9)
    fig.colorbar(shade, ax=ax, label="l1 range reaching the point (m)", shrink=0.8)
    return save_figure(fig, path)
