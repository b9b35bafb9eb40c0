"""PNG figures that mirror the paper's (Figs. 6 and 9): line features, feature error, force and
tip displacement, image-plane traces, and a 3D snapshot. Matplotlib with the Agg backend."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from tdacm import trajectories as trj
from tdacm.experiments.runner import Trace


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def line_features(traces: dict[str, Trace], path: Path) -> Path:
    """theta_i and rho_i against time, desired dashed (paper Fig. 6a-b, 9a-b)."""
    fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for label, tr in traces.items():
        for i in range(tr.s.shape[1] // 2):
            axes[0].plot(tr.t, tr.s[:, 2 * i], lw=1, label=f"{label} θ{i + 1}")
            axes[1].plot(tr.t, tr.s[:, 2 * i + 1], lw=1, label=f"{label} ρ{i + 1}")
    tr0 = next(iter(traces.values()))
    for i in range(tr0.s_d.shape[1] // 2):
        axes[0].plot(tr0.t, tr0.s_d[:, 2 * i], "k--", lw=0.8)
        axes[1].plot(tr0.t, tr0.s_d[:, 2 * i + 1], "k--", lw=0.8)
    axes[0].set_ylabel("θ (rad)")
    axes[1].set_ylabel("ρ (normalised)")
    axes[1].set_xlabel("t (s)")
    axes[0].legend(fontsize=6, ncol=3)
    return _save(fig, path)


def feature_error(traces: dict[str, Trace], path: Path) -> Path:
    """||e_s|| (log scale) and the element errors (paper Fig. 9c)."""
    fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for label, tr in traces.items():
        axes[0].semilogy(tr.t, np.maximum(tr.e_s_norm, 1e-8), lw=1, label=label)
        axes[1].plot(tr.t, tr.E_s, lw=0.7)
    axes[0].set_ylabel("||e_s||")
    axes[1].set_ylabel("e_s elements")
    axes[1].set_xlabel("t (s)")
    axes[0].legend(fontsize=7)
    return _save(fig, path)


def force(traces: dict[str, Trace], path: Path) -> Path:
    """f_n and f_dn, and the tip displacement p_t (paper Fig. 6c, 9e)."""
    fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    tr0 = next(iter(traces.values()))
    axes[0].plot(tr0.t, tr0.f_dn, "k--", lw=1, label="f_dn")
    for label, tr in traces.items():
        axes[0].plot(tr.t, tr.f_n, lw=1, label=f"{label} f_n")
        axes[1].plot(tr.t, 1e3 * tr.pen, lw=1, label=label)
    axes[0].set_ylabel("normal force (N)")
    axes[1].set_ylabel("p_t (mm)")
    axes[1].set_xlabel("t (s)")
    axes[0].legend(fontsize=7)
    axes[1].legend(fontsize=7)
    return _save(fig, path)


def image_plane(traces: dict[str, Trace], path: Path) -> Path:
    """Initial and final images of the target and the vertex traces; desired in magenta
    (paper Fig. 6d, 9d). Vertices are intersections of consecutive lines."""
    fig, ax = plt.subplots(figsize=(6, 5))

    def vertices(s: np.ndarray) -> np.ndarray:
        n = s.size // 2
        L = np.stack([np.sin(s[0::2]), np.cos(s[0::2]), -s[1::2]], 1)
        V = [np.cross(L[i], L[(i + 1) % n]) for i in range(n)]
        return np.array([v[:2] / v[2] for v in V])

    tr0 = next(iter(traces.values()))
    vd = vertices(tr0.s_d[-1])
    ax.fill(vd[:, 0], vd[:, 1], fill=False, ec="m", lw=2, label="desired (final)")
    for (label, tr), ls in zip(traces.items(), ["--", "-", ":", "-."], strict=False):
        ok = np.all(np.isfinite(tr.s), axis=1)
        S = tr.s[ok]
        if S.shape[0] == 0:
            continue
        trace = np.array([vertices(s) for s in S[:: max(1, S.shape[0] // 400)]])
        for j in range(trace.shape[1]):
            ax.plot(trace[:, j, 0], trace[:, j, 1], lw=0.6, ls=ls)
        v0, v1 = vertices(S[0]), vertices(S[-1])
        ax.fill(v0[:, 0], v0[:, 1], fill=False, ec="tab:gray", ls=ls, label=f"{label} initial")
        ax.fill(v1[:, 0], v1[:, 1], fill=False, ec="tab:blue", ls=ls, label=f"{label} final")
    ax.set_xlabel("x (normalised)")
    ax.set_ylabel("y (normalised)")
    ax.invert_yaxis()
    ax.set_aspect("equal")
    ax.legend(fontsize=7)
    return _save(fig, path)


def snapshot_3d(traces: dict[str, Trace], path: Path) -> Path:
    """Camera/probe path, the wall and the target in 3D (paper Fig. 7, 10). The ideal plant has
    no arm or UAV body; with the compliant model the backbone is drawn by the model runner."""
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(111, projection="3d")
    tgt = trj.triangle_target()
    for P1, P2 in zip(tgt.P1, tgt.P2, strict=True):
        ax.plot([P1[0], P2[0]], [P1[1], P2[1]], [P1[2], P2[2]], "m", lw=2)
    xx, zz = np.meshgrid(np.linspace(-0.15, 0.15, 2), np.linspace(-0.12, 0.15, 2))
    ax.plot_surface(xx, np.zeros_like(xx), zz, alpha=0.15, color="gray")
    for label, tr in traces.items():
        ax.plot(tr.p_cam[:, 0], tr.p_cam[:, 1], tr.p_cam[:, 2], lw=1, label=f"{label} camera")
        ax.scatter(*tr.p_cam[-1], s=20)
    ax.plot(tr.p_cam_d[:, 0], tr.p_cam_d[:, 1], tr.p_cam_d[:, 2], "k--", lw=0.8, label="desired")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.legend(fontsize=7)
    return _save(fig, path)


def all_figures(traces: dict[str, Trace], out: Path, prefix: str) -> list[str]:
    out.mkdir(parents=True, exist_ok=True)
    made = [
        line_features(traces, out / f"{prefix}_line_features.png"),
        feature_error(traces, out / f"{prefix}_feature_error.png"),
        force(traces, out / f"{prefix}_force.png"),
        image_plane(traces, out / f"{prefix}_image_plane.png"),
        snapshot_3d(traces, out / f"{prefix}_3d.png"),
    ]
    return [p.name for p in made]
