"""PNG plots of a scenario run: vehicle position and attitude, l1/l2/theta, mount wrench, cable tensions, and the tape's side contact."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from aerial_tapearm.arm.plots import save_figure
from aerial_tapearm.scenario.checks import RunRecord


def _figure(rows: int, title: str):  # type: ignore[no-untyped-def]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(rows, 1, figsize=(8.0, 2.3 * rows), dpi=110, sharex=True, squeeze=False)
    fig.suptitle(title, fontsize=10)
    return plt, fig, axes[:, 0]


def _shade_steps(ax, rec: RunRecord) -> None:  # type: ignore[no-untyped-def]
    for i, (_label, (a, b)) in enumerate(sorted(rec.steps.items(), key=lambda kv: kv[1][0])):
        if i % 2 == 0:
            ax.axvspan(a, b, color="0.94", zorder=0)


def _finish(fig, axes, rec: RunRecord, path: Path) -> Path:  # type: ignore[no-untyped-def]
    """Shade the steps, add the grid and the time axis, and write the figure."""
    for a in axes:
        _shade_steps(a, rec)
        a.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    return save_figure(fig, path)


def plot_run(rec: RunRecord, out_dir: str | Path, title: str) -> list[Path]:
    """Write vehicle.png, arm.png, wrench.png and cables.png into ``out_dir`` (and contact.png when the world pressed the
    tape's side); returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    c = rec.channels
    t = c["t_s"]
    paths = []

    if "position_world_m" in c:
        plt, fig, ax = _figure(3, f"{title}: vehicle")
        for i, name in enumerate("xyz"):
            ax[0].plot(t, c["position_world_m"][:, i], label=f"{name}")
            ax[0].plot(t, c["setpoint_world_m"][:, i], "--", lw=0.8, color=ax[0].lines[-1].get_color())
        ax[0].set_ylabel("position (m)")
        ax[0].legend(fontsize=7, ncol=3)
        ax[1].plot(t, c["roll_deg"], label="roll")
        ax[1].plot(t, c["pitch_deg"], label="pitch")
        ax[1].plot(t, c["tilt_deg"], label="tilt", color="k", lw=0.8)
        ax[1].set_ylabel("attitude (deg)")
        ax[1].legend(fontsize=7, ncol=3)
        ax[2].plot(t, c["position_error_m"], color="tab:red")
        ax[2].set_ylabel("position error (m)")
        paths.append(_finish(fig, ax, rec, out / "vehicle.png"))

    plt, fig, ax = _figure(3, f"{title}: arm")
    ax[0].plot(t, c["l1_m"], label="l1")
    ax[0].plot(t, c["reference_l1_m"], "--", lw=0.8, color="tab:blue")
    ax[0].plot(t, c["l2_m"], label="l2")
    ax[0].plot(t, c["reference_l2_m"], "--", lw=0.8, color="tab:orange")
    ax[0].set_ylabel("length (m)")
    ax[0].legend(fontsize=7)
    ax[1].plot(t, np.degrees(c["theta_rad"]), label="theta measured")
    ax[1].plot(t, np.degrees(c["reference_theta_rad"]), "--", lw=0.8, label="reference")
    ax[1].set_ylabel("theta (deg)")
    ax[1].legend(fontsize=7)
    ax[2].plot(t, c["tool_x_m"], label="tool x")
    ax[2].plot(t, c["tool_y_m"], label="tool y")
    ax[2].set_ylabel("arm plane (m)")
    ax[2].legend(fontsize=7)
    paths.append(_finish(fig, ax, rec, out / "arm.png"))

    plt, fig, ax = _figure(2, f"{title}: wrench the arm puts on its mount (body frame)")
    for i, name in enumerate("xyz"):
        ax[0].plot(t, c["mount_force_body_n"][:, i], label=f"F{name}")
        ax[1].plot(t, c["mount_torque_body_nm"][:, i], label=f"T{name}")
    ax[0].set_ylabel("force (N)")
    ax[1].set_ylabel("torque (N·m)")
    for a in ax:
        a.legend(fontsize=7, ncol=3)
    paths.append(_finish(fig, ax, rec, out / "wrench.png"))

    plt, fig, ax = _figure(1, f"{title}: cable tensions")
    ax[0].plot(t, c["cable_left_tension_n"], label="left")
    ax[0].plot(t, c["cable_right_tension_n"], label="right")
    ax[0].set_ylabel("tension (N)")
    ax[0].legend(fontsize=7)
    paths.append(_finish(fig, ax, rec, out / "cables.png"))

    statics = c.get("tape_contact_statics_n")
    if statics is not None and np.isfinite(statics).any():  # the world pressed the tape's side: contact.png
        plt, fig, ax = _figure(2, f"{title}: the tape's contact with the world")
        ax[0].plot(t, c["tape_contact_force_n"], label="contact force (measured)")
        ax[0].plot(t, statics, "--", label="statics at the measured deflection")
        ax[0].set_ylabel("force (N)")
        ax[0].legend(fontsize=7)
        ax[1].plot(t, np.abs(c["tape_contact_deflection_m"]) * 1e3, color="tab:green")
        ax[1].set_ylabel("deflection (mm)")
        paths.append(_finish(fig, ax, rec, out / "contact.png"))
    return paths
