"""Figures of a hunt: trajectory (Fig. 3a style), per-step D (Fig. 3b), animation, env frames."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import matplotlib

# Figures are written to files: pick the file-only backend, unless the user chose one already
# (MPLBACKEND, as Jupyter sets it, or pyplot imported first: then a `human` render can show).
if not os.environ.get("MPLBACKEND") and "matplotlib.pyplot" not in sys.modules:
    matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import animation  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402

HUNTER_COLOURS = ["tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:pink"]


def _arena(ax, obstacles, size):
    ax.set_xlim(0, size)
    ax.set_ylim(0, size)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    for x, y, r in obstacles:
        if r > 0:
            ax.add_patch(plt.Circle((x, y), r, color="0.55", alpha=0.8))


def trajectory_figure(positions, obstacles, kl, kl_bound, arena_size, attack_radius,
                      captured: bool, path: str | Path | None = None, title: str = ""):
    """Tracks of one episode; hunter tracks are coloured by the step's D (log scale).

    ``positions`` (T+1, M+1, 2) with the target last; ``kl`` (T,).
    """
    M = positions.shape[1] - 1
    fig, ax = plt.subplots(figsize=(6.4, 5.6), dpi=120)
    _arena(ax, obstacles, arena_size)
    norm = LogNorm(vmin=max(kl_bound / 10, 1e-6), vmax=max(kl.max(), kl_bound * 10))
    for i in range(M):
        seg = np.stack([positions[:-1, i], positions[1:, i]], 1)
        lc = LineCollection(seg, cmap="coolwarm", norm=norm, linewidths=2.0)
        lc.set_array(np.maximum(kl, norm.vmin))
        ax.add_collection(lc)
        ax.plot(*positions[0, i], "o", color=HUNTER_COLOURS[i % 6], ms=5)
        ax.plot(*positions[-1, i], "^", color=HUNTER_COLOURS[i % 6], ms=7,
                label=("hunter 1 (jammer)" if i == 0 else f"hunter {i + 1}"))
    ax.plot(positions[:, M, 0], positions[:, M, 1], "k--", lw=1.2, label="target")
    ax.plot(*positions[-1, M], "k*", ms=12)
    ax.add_patch(plt.Circle(positions[-1, M], attack_radius, fill=False, ls=":", color="k"))
    cb = fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap="coolwarm"), ax=ax, shrink=0.8)
    cb.set_label("per-step D (KL) [nats]")
    cb.ax.axhline(kl_bound, color="k", lw=1.5)
    ax.set_title(title or ("captured" if captured else "not captured") + f" after {len(kl)} decisions")
    ax.legend(loc="best", fontsize=7, framealpha=0.6)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path)
        plt.close(fig)
    return fig


def kl_figure(kl, active, kl_bound, decision_period, path=None, title="Per-step D over episodes"):
    """Mean per-step D across episodes with its 10-90 % band and the 2 eps^2 line (Fig. 3b)."""
    kl = np.where(active, kl, np.nan)
    steps = np.arange(1, kl.shape[0] + 1)
    with np.errstate(all="ignore"):
        mean = np.nanmean(kl, axis=1)
        lo, hi = np.nanpercentile(kl, 10, axis=1), np.nanpercentile(kl, 90, axis=1)
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    ax.fill_between(steps, lo, hi, alpha=0.3, label="10-90 % of episodes")
    ax.plot(steps, mean, lw=1.5, label="mean over running episodes")
    ax.axhline(kl_bound, color="r", ls="--", label=r"bound $2\epsilon^2$")
    ax.set_yscale("log")
    ax.set_xlabel(f"decision step (x {decision_period:g} s)")
    ax.set_ylabel("D(Q0||Q1) [nats]")
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path)
        plt.close(fig)
    return fig


def render_frame(positions, obstacles, arena_size, attack_radius, size_px=480) -> np.ndarray:
    """One RGB frame (H, W, 3) uint8 of the current world (the envs' ``rgb_array``)."""
    fig, ax = plt.subplots(figsize=(size_px / 100, size_px / 100), dpi=100)
    _arena(ax, obstacles, arena_size)
    M = positions.shape[0] - 1
    for i in range(M):
        ax.plot(*positions[i], "o", color=HUNTER_COLOURS[i % 6], ms=6)
    ax.plot(*positions[M], "k*", ms=10)
    ax.add_patch(plt.Circle(positions[M], attack_radius, fill=False, ls=":", color="k"))
    fig.tight_layout()
    fig.canvas.draw()
    frame = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return frame


def animate(positions, obstacles, kl, kl_bound, arena_size, attack_radius, path, fps=15, stride=2,
            detected=None):
    """Animated GIF of one episode (Pillow writer; no external encoder needed). With ``detected``
    (T,), whether the target detected a transmission at each step, the target turns red and the
    caption says "alarmed" from its first detection on (what gates an alert-gated target's sprint)."""
    M = positions.shape[1] - 1
    fig, ax = plt.subplots(figsize=(4.8, 4.8), dpi=80)
    _arena(ax, obstacles, arena_size)
    trails = [ax.plot([], [], "-", color=HUNTER_COLOURS[i % 6], lw=1.2)[0] for i in range(M)]
    dots = [ax.plot([], [], "o", color=HUNTER_COLOURS[i % 6], ms=6)[0] for i in range(M)]
    ttrail, = ax.plot([], [], "k--", lw=1.0)
    tdot, = ax.plot([], [], "k*", ms=10)
    ring = plt.Circle(positions[0, M], attack_radius, fill=False, ls=":", color="k")
    ax.add_patch(ring)
    label = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", fontsize=8)
    frames = list(range(0, positions.shape[0], stride))
    if frames[-1] != positions.shape[0] - 1:
        frames.append(positions.shape[0] - 1)

    def draw(t):
        for i in range(M):
            trails[i].set_data(positions[: t + 1, i, 0], positions[: t + 1, i, 1])
            dots[i].set_data([positions[t, i, 0]], [positions[t, i, 1]])
        ttrail.set_data(positions[: t + 1, M, 0], positions[: t + 1, M, 1])
        tdot.set_data([positions[t, M, 0]], [positions[t, M, 1]])
        ring.center = positions[t, M]
        d = kl[t - 1] if t > 0 else np.nan
        text = f"step {t}  D = {d:.2g} ({'covert' if d <= kl_bound else 'VIOLATION'})"
        if detected is not None:
            heard = t > 0 and bool(np.any(detected[:t]))
            tdot.set_color("r" if heard else "k")
            text += "  target: " + ("ALARMED" if heard else "unaware")
        label.set_text(text)
        return [*trails, *dots, ttrail, tdot, ring, label]

    anim = animation.FuncAnimation(fig, draw, frames=frames, blit=False)
    anim.save(str(path), writer=animation.PillowWriter(fps=fps))
    plt.close(fig)


def shown_episode(captured) -> int:
    """The episode an episode figure shows: the first captured one, else the first."""
    captured = np.asarray(captured)
    return int(captured.argmax()) if captured.any() else 0


def episode_figures(positions, obstacles, kl, active, captured, lengths, kl_bound, decision_period,
                    arena_size, attack_radius, out: Path, trajectory: str = "trajectory.png",
                    kl_name: str | None = "kl_per_step.png", gif: str | None = None, label: str = "",
                    detected=None) -> int:
    """The figures of a batch of episodes (a rollout's arrays, or a saved ``rollout.npz``'s):
    the shown episode's tracks (``trajectory``) and, optionally, its animation (``gif``, with the
    target's alarm when ``detected`` (T, B) is given), and every episode's per-step D
    (``kl_name``). Returns the episode shown."""
    out = Path(out)
    ep = shown_episode(captured)
    T = int(lengths[ep])
    outcome = "captured" if captured[ep] else "escaped"
    args = (positions[:T + 1, ep], obstacles[ep], kl[:T, ep], float(kl_bound), arena_size, attack_radius)
    trajectory_figure(*args, bool(captured[ep]), out / trajectory,
                      title=f"{label + ' ' if label else ''}episode {ep}: {outcome} after {T} decisions")
    if kl_name is not None:
        kl_figure(kl, active, kl_bound, decision_period, out / kl_name,
                  title=f"Per-step D over {kl.shape[1]} episodes{f' ({label})' if label else ''}")
    if gif is not None:
        animate(*args, out / gif, detected=None if detected is None else np.asarray(detected)[:T, ep])
    return ep
