"""The grid's figures (like the paper's Figs. 5-11): sigma-level maps with status markers,
categorical maps of the contributing dispersion and condition; the nominal runs' status beside
their failure causes, and their lock slack; written atomically as PNG."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..interface.names import (
    FAILURE_CAUSES,
    HELD_BY_AIR,
    NOT_RELEASED,
    NUMERICAL,
    STILL_MOVING,
    TIPS_IN_CONTACT,
    UNKNOWN_CAUSE,
)
from .analysis import GridResult
from .sigma import DANGER, EVALUATIONS, FAILURE, SUCCESS

SIGMA_CLIP = (-2.0, 10.0)  # colour range of the sigma-level maps
# The failure-cause map's categories, in legend order, and one colour each (0-255 RGB), shared by
# the figures and the grid view (marsdeploy_tools.viewer): the same colour is the same cause.
NO_FAILURE = "no failure"
CAUSE_CATEGORIES = (NO_FAILURE, *FAILURE_CAUSES)
CAUSE_COLOURS = {
    NO_FAILURE: (235, 235, 235),
    STILL_MOVING: (31, 119, 180),
    HELD_BY_AIR: (214, 39, 40),
    NOT_RELEASED: (148, 103, 189),
    TIPS_IN_CONTACT: (255, 127, 14),
    NUMERICAL: (127, 127, 127),
    UNKNOWN_CAUSE: (0, 0, 0),
}
STATUS_COLOURS = {SUCCESS: (44, 160, 44), DANGER: (255, 187, 120), FAILURE: (60, 60, 60)}
# The lock-slack map's colour range, s, on a log scale: from a lock 1 ms before the end (a finer
# slack reads the same) to the paper's whole 2 s window after the last release (Sec. 5.3).
SLACK_RANGE_S = (1.0e-3, 2.0)
# Points whose last lock comes less than this before the end are marked: 5 % of the paper's 2 s
# window, a deployment that a slightly slower stroke or an earlier end turns into a failure.
NEAR_END_S = 0.1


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


def _map_axes(ax, title: str) -> None:
    """Title and the (F, T_SR) axis labels shared by every map."""
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("deployment torque scale F")
    ax.set_ylabel("right-wing delay T_SR [s]")


def _category_mesh(ax, grid: GridResult, labels: np.ndarray, categories: list[str], cmap) -> None:
    """Each point's label drawn as its category's index, one colour per category."""
    idx = np.array([[categories.index(x) for x in row] for row in labels], float)
    ax.pcolormesh(
        _mesh_edges(grid.F),
        _mesh_edges(grid.T_SR),
        idx.T,
        cmap=cmap,
        vmin=-0.5,
        vmax=len(categories) - 0.5,
        shading="flat",
    )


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
    _map_axes(ax, title)
    return im


def _categorical_map(ax, grid: GridResult, labels: np.ndarray, categories: list[str], title: str):
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    cmap = ListedColormap(plt.get_cmap("tab10").colors[: len(categories)])
    _category_mesh(ax, grid, labels, categories, cmap)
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
    _map_axes(ax, title)


def cause_map(grid: GridResult) -> np.ndarray:
    """(len(F), len(T_SR)) failure causes of the nominal runs (NO_FAILURE where none failed)."""
    return grid.runs_array(lambda r: r.cause or NO_FAILURE)


def nominal_status_map(grid: GridResult) -> np.ndarray:
    """(len(F), len(T_SR)) status of the nominal runs."""
    return grid.runs_array(lambda r: r.status)


def lock_slack_map(grid: GridResult) -> np.ndarray:
    """(len(F), len(T_SR)) lock slack of the nominal runs, s (NaN: a wing never locked)."""
    return grid.runs_array(lambda r: r.lock_slack_s).astype(float)


def _colours(categories, colours: dict) -> list[tuple[float, float, float]]:
    return [tuple(c / 255 for c in colours[k]) for k in categories]


def _label_map(ax, grid: GridResult, labels: np.ndarray, categories, colours: dict, title: str):
    """A map of categorical labels, each category in its fixed colour; the legend lists the
    categories present."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    categories = list(categories)
    cmap = ListedColormap(_colours(categories, colours))
    _category_mesh(ax, grid, labels, categories, cmap)
    present = [k for k in categories if (labels == k).any()]
    handles = [plt.Rectangle((0, 0), 1, 1, color=cmap(categories.index(k))) for k in present]
    ax.legend(handles, present, fontsize=7, loc="upper right", framealpha=0.8)
    _map_axes(ax, title)


def failure_cause_figure(grid: GridResult):
    """The nominal runs' status (left) beside their failure causes (right): whether a failing
    region fails by physics or because the run ended before a slow wing could lock."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(13, 5), constrained_layout=True)
    _label_map(
        axes[0],
        grid,
        nominal_status_map(grid),
        (SUCCESS, DANGER, FAILURE),
        STATUS_COLOURS,
        "status of the nominal runs",
    )
    _label_map(
        axes[1],
        grid,
        cause_map(grid),
        CAUSE_CATEGORIES,
        CAUSE_COLOURS,
        "failure cause of the nominal runs",
    )
    return fig


def lock_slack_figure(grid: GridResult):
    """The nominal runs' lock slack (end time minus the last lock time), log colour scale over
    SLACK_RANGE_S; grey where a wing never locked; a point locking within NEAR_END_S of the end
    is marked."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    slack = lock_slack_map(grid)
    shown = np.ma.masked_invalid(np.clip(slack, *SLACK_RANGE_S))
    cmap = plt.get_cmap("viridis").with_extremes(bad=(0.85, 0.85, 0.85))
    fig, ax = plt.subplots(figsize=(7, 5), constrained_layout=True)
    im = ax.pcolormesh(
        _mesh_edges(grid.F),
        _mesh_edges(grid.T_SR),
        shown.T,
        cmap=cmap,
        norm=LogNorm(*SLACK_RANGE_S),
        shading="flat",
    )
    handles = [plt.Rectangle((0, 0), 1, 1, color=cmap.get_bad())]
    names = ["a wing never locked"]
    near = np.isfinite(slack) & (slack < NEAR_END_S)
    if near.any():
        FF, TT = np.meshgrid(grid.F, grid.T_SR, indexing="ij")
        ax.scatter(FF[near], TT[near], marker="o", s=16, facecolors="none", edgecolors="red")
        handles.append(plt.Line2D([], [], marker="o", ls="", mfc="none", mec="red"))
        names.append(f"locked < {NEAR_END_S:g} s before the end")
    ax.legend(handles, names, fontsize=7, loc="upper right", framealpha=0.8)
    fig.colorbar(im, ax=ax, label="lock slack: end time - last lock time [s]")
    _map_axes(ax, "lock slack of the nominal runs")
    return fig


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
    if grid.runs:
        written.append(save_figure(failure_cause_figure(grid), out / "failure_cause.png"))
        written.append(save_figure(lock_slack_figure(grid), out / "lock_slack.png"))
    return written


def save_figure(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)
    return path
