"""Figures of a manipulator run (matplotlib, PNG): the paper's Fig. 5 and the audit."""

from __future__ import annotations

from pathlib import Path

import numpy as np

MODE_COLORS = {"nominal": "#d9ead3", "soft": "#fff2cc", "hard": "#f4cccc",
               "avoidance": "#f4cccc", "scaled": "#fff2cc", "stopped": "#cccccc",
               "fallback": "#b4a7d6"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def mode_bands(ax, t: np.ndarray, modes: list[str], Ts: float) -> None:
    """Shade the background by the active mode."""
    if not len(t):
        return
    start = 0
    for k in range(1, len(modes) + 1):
        if k == len(modes) or modes[k] != modes[start]:
            ax.axvspan(t[start], t[k - 1] + Ts, color=MODE_COLORS.get(modes[start], "#eeeeee"),
                       lw=0, zorder=0)
            start = k


def _legend_patches(modes: list[str]):
    from matplotlib.patches import Patch

    return [Patch(color=MODE_COLORS.get(m, "#eeeeee"), label=m) for m in dict.fromkeys(modes)]


def save_figures(out: Path, log, metrics: dict, joint_names: list[str]) -> list[Path]:
    """joints.png, modes.png, distance.png, solve_times.png in ``out``."""
    plt = _plt()
    out = Path(out)
    t = np.asarray(log.t)
    Ts = metrics["Ts"]
    q = np.asarray(log.q)[:-1]
    files = []

    fig, ax = plt.subplots(figsize=(8, 4.5))
    mode_bands(ax, t, log.mode, Ts)
    for i in range(q.shape[1]):
        ax.plot(t, q[:, i], label=joint_names[i] if i < len(joint_names) else f"q{i}")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("joint position (rad)")
    ax.set_title(f"Joint positions, {metrics['controller']} on {metrics['scenario']} "
                 f"({metrics['robot']})")
    ax.legend(handles=ax.get_legend_handles_labels()[0] + _legend_patches(log.mode),
              loc="best", fontsize=8)
    files.append(_save(fig, out / "joints.png"))

    fig, ax = plt.subplots(figsize=(8, 2.2))
    names = list(dict.fromkeys(log.mode))
    ax.step(t, [names.index(m) for m in log.mode], where="post", color="k")
    ax.set_yticks(range(len(names)), names)
    ax.set_xlabel("time (s)")
    ax.set_title("Active mode")
    files.append(_save(fig, out / "modes.png"))

    fig, ax = plt.subplots(figsize=(8, 3.5))
    mode_bands(ax, t, log.mode, Ts)
    ax.plot(t, log.distance, label="true robot-human distance", color="C0")
    ax.plot(t, log.s_p, label="ISO/TS 15066 protective distance S_p", color="C3", ls="--")
    sw = np.asarray(log.swept_distance, float)
    if np.isfinite(sw).any():
        ax.plot(t, sw, label="distance to swept volumes (controller)", color="C2", lw=0.8)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("distance (m)")
    ax.set_ylim(bottom=min(-0.05, float(np.nanmin(log.distance)) - 0.02),
                top=max(1.0, min(2.5, float(np.nanmax(log.distance)))))
    ax.legend(loc="best", fontsize=8)
    ax.set_title("Minimum distance")
    files.append(_save(fig, out / "distance.png"))

    fig, ax = plt.subplots(figsize=(8, 3))
    ax.plot(t, log.step_ms, label="whole control step", lw=0.8)
    ax.plot(t, log.solve_ms, label="optimiser", lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("time (ms)")
    ax.set_yscale("log")
    ax.legend(loc="best", fontsize=8)
    ax.set_title("Computation per step")
    files.append(_save(fig, out / "solve_times.png"))
    return files


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path
