"""The grid's figures (like the paper's Figs. 5-11): sigma-level maps with status markers,
categorical maps of the contributing dispersion and condition; written atomically as PNG."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .analysis import GridResult
from .sigma import DANGER, EVALUATIONS, FAILURE, SUCCESS

SIGMA_CLIP = (-2.0, 10.0)  # colour range of the sigma-level maps


def _mesh_edges(v: np.ndarray) -> np.ndarray:
    if len(v) == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = (v[:-1] + v[1:]) / 2
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


def _status_markers(ax, grid: GridResult, status: np.ndarray) -> None:
    FF, TT = np.meshgrid(grid.F, grid.T_SR, indexing="ij")
    for st, marker, colour in (
        (SUCCESS, "o", "white"),
        (DANGER, "^", "orange"),
        (FAILURE, "x", "black"),
    ):
        m = status == st
        if m.any():
            edge = {} if marker == "x" else {"edgecolors": "black", "linewidths": 0.5}
            ax.scatter(FF[m], TT[m], marker=marker, s=14, c=colour, label=st.capitalize(), **edge)


def sigma_map(ax, grid: GridResult, values: np.ndarray, status: np.ndarray, title: str):
    import matplotlib.pyplot as plt

    v = np.clip(values.astype(float), *SIGMA_CLIP)
    cmap = plt.get_cmap("viridis").copy()
    im = ax.pcolormesh(
        _mesh_edges(grid.F),
        _mesh_edges(grid.T_SR),
        v.T,
        cmap=cmap,
        vmin=SIGMA_CLIP[0],
        vmax=SIGMA_CLIP[1],
        shading="flat",
    )
    _status_markers(ax, grid, status)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("deployment torque scale F")
    ax.set_ylabel("right-wing delay T_SR [s]")
    return im


def _categorical_map(ax, grid: GridResult, labels: np.ndarray, categories: list[str], title: str):
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    idx = np.array([[categories.index(x) for x in row] for row in labels], float)
    cmap = ListedColormap(plt.get_cmap("tab10").colors[: len(categories)])
    ax.pcolormesh(
        _mesh_edges(grid.F),
        _mesh_edges(grid.T_SR),
        idx.T,
        cmap=cmap,
        vmin=-0.5,
        vmax=len(categories) - 0.5,
        shading="flat",
    )
    handles = [plt.Rectangle((0, 0), 1, 1, color=cmap(i)) for i in range(len(categories))]
    danger = grid.array(lambda p: p.danger_point).astype(bool)
    if danger.any():  # danger points apart: their contribution follows the danger rule
        FF, TT = np.meshgrid(grid.F, grid.T_SR, indexing="ij")
        ax.scatter(
            FF[danger], TT[danger], marker="^", s=14, c="orange", edgecolors="black", linewidths=0.5
        )
        handles.append(plt.Line2D([], [], marker="^", ls="", mfc="orange", mec="black"))
        categories = [*categories, "danger point"]
    ax.legend(handles, categories, fontsize=7, loc="upper right", framealpha=0.8)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("deployment torque scale F")
    ax.set_ylabel("right-wing delay T_SR [s]")


def write_figures(grid: GridResult, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    for d in grid.dispersions:
        status = grid.array(lambda p, d=d: p.status[d])
        fig, axes = plt.subplots(1, 4, figsize=(17, 4.2), constrained_layout=True)
        for ax, e in zip(axes[:3], EVALUATIONS, strict=True):
            im = sigma_map(
                ax,
                grid,
                grid.array(lambda p, d=d, e=e: p.n[d][e]),
                status,
                f"sigma level of the {e.replace('_', ' ')} margin",
            )
        im = sigma_map(
            ax=axes[3],
            grid=grid,
            values=grid.array(lambda p, d=d: p.n_min[d]),
            status=status,
            title=f"n_min ({d.replace('_', ' ')})",
        )
        axes[3].legend(fontsize=7, loc="upper right", framealpha=0.8)
        fig.colorbar(im, ax=axes, shrink=0.9, label="sigma level n")
        fig.suptitle(f"Sigma levels for the dispersion of {d.replace('_', ' ')}")
        written.append(save_figure(fig, out / f"sigma_{d}.png"))
    status = grid.array(lambda p: p.overall_status)
    for name, get, title in (
        ("n_min_total", lambda p: p.n_min_total, "total minimum sigma level n_min_total"),
        ("n_combined", lambda p: p.n_combined, "combined sigma level (all dispersions together)"),
    ):
        fig, ax = plt.subplots(figsize=(6.5, 5), constrained_layout=True)
        im = sigma_map(ax, grid, grid.array(get), status, title)
        ax.legend(fontsize=7, loc="upper right", framealpha=0.8)
        fig.colorbar(im, ax=ax, label="sigma level n")
        written.append(save_figure(fig, out / f"{name}.png"))
    for name, get, cats, title in (
        (
            "V_contributing",
            lambda p: p.V_contributing,
            [*grid.dispersions, FAILURE],
            "dispersion contributing to n_min_total (V_contributing)",
        ),
        (
            "E_contributing",
            lambda p: p.E_contributing,
            [*EVALUATIONS, FAILURE],
            "safe-deployment condition contributing (E_contributing)",
        ),
    ):
        fig, ax = plt.subplots(figsize=(6.5, 5), constrained_layout=True)
        _categorical_map(ax, grid, grid.array(get), cats, title)
        written.append(save_figure(fig, out / f"{name}.png"))
    return written


def save_figure(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)
    return path
