"""Figures of the benchmark, like the paper's Figs. 5-8 (matplotlib's object API, PNG files).

No pyplot and no global backend change: each figure is a ``matplotlib.figure.Figure`` drawn on
an Agg canvas.

- :func:`convergence_figure`: log10 of the best fitness against iterations or evaluations, for
  each algorithm the best of its runs (Fig. 5: PSO variants in one panel, the others in another);
- :func:`segments_figure`: SHCP's best run with the iterations where CMA-ES ran shaded, beside
  LIW-PSO and CMA-ES alone (Fig. 8);
- :func:`configurations_figure`: final configurations in 3D, modules as cubes in the base frame
  Σ_b (Figs. 6-7);
- :func:`plot_bench`: all of them from a bench output folder (``runs.csv``, ``history_*.npz``).
"""

from __future__ import annotations

import io
import itertools
import math
import os
import warnings
from collections.abc import Mapping
from collections.abc import Set as AbstractSet
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from ..model.cases import load_case
from ..model.chain import Chain, load_chain
from ..model.kinematics import module_poses
from ..search.registry import GLOBAL_METHODS, label
from ..writing import name_as_file_part, write_atomic
from .runs import load_histories, read_runs

__all__ = [
    "PSO_VARIANTS",
    "best_runs",
    "convergence_figure",
    "segments_figure",
    "configurations_figure",
    "plot_bench",
]

# the left panel of Fig. 5: SHCP and the variants of the particle swarm
PSO_VARIANTS = ("shcp",) + tuple(m.name for m in GLOBAL_METHODS.values() if m.family == "pso")
_FLOOR = 1e-17  # log10 of an exact zero is drawn at this level


def best_runs(histories: dict) -> dict[str, dict]:
    """Per algorithm, the history of its run with the lowest final best fitness."""
    out: dict[str, dict] = {}
    for (algorithm, _seed), h in sorted(histories.items()):
        if algorithm not in out or h["best_f"][-1] < out[algorithm]["best_f"][-1]:
            out[algorithm] = h
    return out


def _log10(f: np.ndarray) -> np.ndarray:
    return np.log10(np.maximum(np.asarray(f, float), _FLOOR))


def _log_ticks(ax) -> None:
    """Tick labels of a log x axis that do not collide: the decades when the data span more
    than about a decade and a half; else 1, 2 and 5 of each decade as plain numbers (matplotlib's
    own choice labelled every minor tick in powers-of-ten notation, which ran into each other)."""
    lo, hi = ax.dataLim.intervalx
    if lo > 0 and np.log10(hi / lo) > 1.5:
        ax.xaxis.set_major_locator(LogLocator(base=10))
        ax.xaxis.set_minor_locator(LogLocator(base=10, subs=tuple(range(2, 10))))
        ax.xaxis.set_minor_formatter(NullFormatter())
    else:
        ax.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.0f}"))
        ax.xaxis.set_minor_locator(LogLocator(base=10, subs=tuple(range(2, 10))))
        ax.xaxis.set_minor_formatter(NullFormatter())


def convergence_figure(histories: dict, *, case: str, x: str = "iteration") -> Figure:
    """Fig. 5 for one case: ``x`` is ``"iteration"`` or ``"evaluations"``."""
    best = {a: h for a, h in best_runs(histories).items() if "+" not in a}  # + IPOPT: same curve
    groups = [
        [a for a in PSO_VARIANTS if a in best],
        ["shcp"] + [a for a in best if a not in PSO_VARIANTS],
    ]
    groups = [g for g in groups if any(a in best for a in g)]
    fig = Figure(figsize=(6.5 * len(groups), 4.6))
    axes = fig.subplots(1, len(groups), squeeze=False)
    colors = matplotlib.color_sequences["tab10"]  # the colours of the tab10 colormap
    for ax, group, title in zip(
        axes[0], groups, ["SHCP and PSO variants", "SHCP, meta-heuristics and hybrids"]
    ):
        styles = itertools.cycle(["--", "-.", ":", "-"])
        for k, algorithm in enumerate(a for a in group if a in best):
            h = best[algorithm]
            xs = np.arange(1, h["best_f"].size + 1) if x == "iteration" else h["nfev"]
            if algorithm == "shcp":
                style = {"color": "black", "lw": 2.4, "ls": "-"}
            else:
                style = {"color": colors[k % 10], "lw": 1.3, "ls": next(styles)}
            ax.plot(xs, _log10(h["best_f"]), label=label(algorithm), **style)
        if x == "iteration":
            ax.set_xlabel("iteration")
        else:  # populations differ by up to 20x (CMA-ES 13, DE 240): a log axis shows them all
            ax.set_xscale("log")
            _log_ticks(ax)
            ax.set_xlabel("fitness evaluations (log scale)")
        ax.set_ylabel("log10 best fitness")
        ax.set_title(f"{case}: {title}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return fig


def segments_figure(histories: dict, *, case: str) -> Figure:
    """Fig. 8 for one case: SHCP's best run, CMA-ES segments shaded, with LIW-PSO and CMA-ES.

    The title says what is shaded only when SHCP's best run used CMA-ES at all."""
    best = best_runs(histories)
    fig = Figure(figsize=(7.5, 4.6))
    ax = fig.subplots()
    h = best["shcp"]
    running = np.asarray(h["algorithm"]).astype(str)
    starts = np.flatnonzero(np.r_[True, running[1:] != running[:-1]])
    ends = np.r_[starts[1:], running.size]
    shaded = 0
    for s, e in zip(starts, ends):
        if running[s] == "cma":
            ax.axvspan(
                s + 0.5,
                e + 0.5,
                color="tab:orange",
                alpha=0.18,
                label="SHCP runs CMA-ES" if not shaded else None,
            )  # one legend entry
            shaded += 1
    for algorithm, style in (("pso", "--"), ("cma", ":")):
        if algorithm in best:
            ax.plot(
                np.arange(1, best[algorithm]["best_f"].size + 1),
                _log10(best[algorithm]["best_f"]),
                style,
                label=label(algorithm),
            )
    ax.plot(np.arange(1, h["best_f"].size + 1), _log10(h["best_f"]), "k-", lw=2, label="SHCP")
    ax.set_xlabel("iteration")
    ax.set_ylabel("log10 best fitness")
    if shaded:
        ax.set_title(
            f"{case}: SHCP's segments (shaded: CMA-ES, {shaded} segment"
            f"{'s' if shaded != 1 else ''}; else LIW-PSO)"
        )
    else:
        ax.set_title(f"{case}: SHCP's best run stayed in LIW-PSO (no CMA-ES segment)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


_CUBE_EDGES = [
    (0, 1),
    (1, 3),
    (3, 2),
    (2, 0),
    (4, 5),
    (5, 7),
    (7, 6),
    (6, 4),
    (0, 4),
    (1, 5),
    (2, 6),
    (3, 7),
]


def _draw_chain(ax, chain: Chain, q_rad: np.ndarray, *, color, task_modules: set[str]) -> None:
    T = module_poses(chain, q_rad)
    names = chain.module_names
    index = {n: i for i, n in enumerate(names)}
    for side in ("a", "b"):
        path = [index["base"]] + [i for i, m in enumerate(chain.modules) if m.side == side]
        ax.plot(*T[path, :3, 3].T, "-", color=color, lw=1.5)
    corners = np.array(list(itertools.product((-1, 1), repeat=3)), float)
    for i, module in enumerate(chain.modules):
        half = module.radius_m / np.sqrt(3.0)  # the sphere's radius is half the body diagonal
        pts = T[i, :3, 3] + (half * corners) @ T[i, :3, :3].T
        lw = 2.2 if module.name in task_modules else 0.6
        for a, b in _CUBE_EDGES:
            ax.plot(*pts[[a, b]].T, color=color, lw=lw)


def configurations_figure(
    chain: Chain,
    configurations: list[tuple[str, np.ndarray]],
    *,
    title: str,
    task_modules: AbstractSet[str] = frozenset(),
) -> Figure:
    """Figs. 6-7: the chain at each ``(label, q_rad)`` in Σ_b, one panel each at one scale (in a
    single panel equal or near solutions hid one another); task modules drawn bold."""
    n = max(1, len(configurations))
    cols = min(n, 2)
    rows = math.ceil(n / cols)
    fig = Figure(figsize=(5.2 * cols, 4.9 * rows + 0.5))
    colors = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]
    P = np.vstack(
        [module_poses(chain, q)[:, :3, 3] for _, q in configurations] or [np.zeros((1, 3))]
    )
    half = 0.6 + np.max(np.ptp(P, axis=0)) / 2
    for k, ((label_, q), color) in enumerate(zip(configurations, itertools.cycle(colors))):
        ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
        _draw_chain(ax, chain, q, color=color, task_modules=set(task_modules))
        centre = module_poses(chain, q)[:, :3, 3].mean(axis=0)
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(centre[2] - half, centre[2] + half)
        ax.set_box_aspect((1, 1, 1))
        ax.set_xlabel("x_b (m)", fontsize=8)
        ax.set_ylabel("y_b (m)", fontsize=8)
        ax.set_zlabel("z_b (m)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.set_title(label_, fontsize=9, color=color)
    fig.suptitle(f"{title} (one panel each, one scale)", fontsize=11)
    handles = [
        Line2D([], [], color="0.2", lw=2.2, label="bold cube: task module"),
        Line2D([], [], color="0.2", lw=0.6, label="thin cube: other module"),
    ]
    fig.legend(handles=handles, loc="lower center", ncol=2, fontsize=8, frameon=False)
    fig.subplots_adjust(left=0.02, right=0.96, top=0.9, bottom=0.06, wspace=0.1, hspace=0.15)
    return fig


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    write_atomic(path, buf.getvalue())
    return path


def plot_bench(
    out: str | os.PathLike,
    *,
    n_configurations: int = 4,
    case_files: Mapping[str, str | os.PathLike] | None = None,
) -> list[Path]:
    """Write every figure of a bench output folder into it; returns the PNG paths.

    ``runs.csv`` names each case by its name; ``case_files`` maps a name to the file (or bundled
    name) it was read from, for the cases that are not bundled ones (``bench --cases my/case7.toml``).
    """
    case_files = case_files or {}
    out = Path(out)
    rows = read_runs(out / "runs.csv")
    written = []
    for case in dict.fromkeys(r["case"] for r in rows):
        part = name_as_file_part(case)  # the case's name in file names: never a path
        npz = out / f"history_{part}.npz"
        histories = load_histories(npz) if npz.is_file() else {}
        if any("+" not in a for a, _ in histories):  # + IPOPT runs repeat their algorithm's curve
            for x in ("iteration", "evaluations"):
                written.append(
                    _save(
                        convergence_figure(histories, case=case, x=x),
                        out / f"convergence_{part}_{x}.png",
                    )
                )
            if any(a == "shcp" for a, _ in histories):
                written.append(
                    _save(segments_figure(histories, case=case), out / f"shcp_segments_{part}.png")
                )
        with warnings.catch_warnings():  # the bench read this case and said so already
            warnings.simplefilter("ignore")
            case_obj = load_case(case_files.get(case, case))
        chain = load_chain(case_obj.chain)
        best: dict[str, dict] = {}
        for r in rows:
            if r["case"] == case and (
                r["algorithm"] not in best
                or r["best_fitness"] < best[r["algorithm"]]["best_fitness"]
            ):
                best[r["algorithm"]] = r
        chosen = sorted(best.values(), key=lambda r: r["best_fitness"])[:n_configurations]
        configs = [
            (
                f"{r['label']} (f = {r['best_fitness']:.2e})",
                np.radians([float(v) for v in r["q_deg"].split()]),
            )
            for r in chosen
        ]
        tasks = {t.module for t in case_obj.targets}
        written.append(
            _save(
                configurations_figure(
                    chain, configs, task_modules=tasks, title=f"{case}: best configurations"
                ),
                out / f"configurations_{part}.png",
            )
        )
    return written
