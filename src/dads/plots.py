"""Figures: x-y traces of skills, planned trajectories with their goals, metric curves.
Every figure function writes one PNG, atomically (``_save``: a killed process leaves the old
file or none, never a truncated one); callers write the data next to it. Positions are in
metres ("x (m)"); skills are labelled "z = (0.0, -1.0)" or, one-hot, "skill 3"."""

from __future__ import annotations

from pathlib import Path

import numpy as np


class _Pyplot:
    """``matplotlib.pyplot`` with the Agg backend (figures go to files), imported at the first
    figure: ``import dads`` and the commands that draw nothing (a training run with no
    evaluation, ``dads --help``, most of the test suite's processes) skip its 0.6-0.8 s."""

    def __getattr__(self, name: str):
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot

        globals()["plt"] = matplotlib.pyplot  # later uses go to the module itself
        return getattr(matplotlib.pyplot, name)


plt = _Pyplot()


def _save(fig, path: Path) -> None:
    """Write the figure to ``path`` through a temporary file in the same directory and
    ``os.replace`` (``safe_io.atomic_write``): never a zero-byte or half-written PNG, whatever kills
    the process, and never written through a symlink planted at ``path``."""
    from dads.safe_io import atomic_write

    path = Path(path)
    try:
        fig.tight_layout()
        atomic_write(path, lambda f: fig.savefig(f, dpi=110, format=path.suffix.lstrip(".") or "png",
                                                 bbox_inches="tight"))  # fmt: skip
    finally:
        plt.close(fig)


def _number(v: float) -> str:
    text = f"{float(v) + 0.0:.2f}"  # + 0.0: no "-0.00"
    return text[:-1] if text.endswith("0") else text


def _one_hot(z: np.ndarray) -> bool:
    z = np.asarray(z, float)
    return z.shape[-1] > 1 and bool(np.all((z == 0) | (z == 1)) and np.all(z.sum(-1) == 1))


def skill_label(z, discrete: bool | None = None) -> str:
    """A skill as a legend shows it: "skill 3" for a discrete (one-hot) skill, else
    "z = (0.0, -1.0)" (two decimals at most). ``discrete=None``: one-hot means discrete (pass
    False for a continuous skill that happens to be one-hot, e.g. (1, 0) on a grid)."""
    z = np.asarray(z, float).ravel()
    if _one_hot(z) if discrete is None else discrete:
        return f"skill {int(z.argmax())}"
    return "z = (" + ", ".join(_number(v) for v in z) + ")"


def _draw_traces(ax, traj: np.ndarray, alive: np.ndarray, xy_dims, skills: np.ndarray, title: str) -> None:
    colors = plt.cm.hsv(np.linspace(0, 1, len(skills), endpoint=False))
    discrete = _one_hot(skills)  # every skill one-hot: discrete skills (a continuous grid has -1s)
    for i in range(traj.shape[1]):
        steps = int(alive[:, i].sum())
        if len(xy_dims) >= 2:
            x, y = traj[:steps, i, xy_dims[0]], traj[:steps, i, xy_dims[1]]
        else:
            x, y = np.arange(steps), traj[:steps, i, xy_dims[0]]
        label = skill_label(skills[i], discrete) if len(skills) <= 16 else None
        ax.plot(x, y, color=colors[i], lw=1.5, label=label)
        ax.plot(x[-1], y[-1], "o", color=colors[i], ms=4)
    ax.plot([0], [0], "k+", ms=10)
    if len(xy_dims) >= 2:
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_aspect("equal", adjustable="datalim")
    else:
        ax.set_xlabel("step")
        ax.set_ylabel("x (m)")
    if len(skills) <= 16:  # beside the axes, where it covers no trace
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    ax.set_title(title)
    ax.grid(alpha=0.3)


def plot_traces(traj: np.ndarray, alive: np.ndarray, xy_dims, skills: np.ndarray, path: Path,
                title: str = "") -> None:  # fmt: skip
    """x-y traces of the skills (x against time when only one coordinate is declared)."""
    fig, ax = plt.subplots(figsize=(5, 5))
    _draw_traces(ax, traj, alive, xy_dims, skills, title)
    _save(fig, path)


def plot_traces_side_by_side(panels: list[tuple], xy_dims, skills: np.ndarray | None, path: Path) -> None:
    """One x-y trace panel per (traj, alive, title), the same ``skills`` in each, side by side;
    a panel (traj, alive, title, skills) brings its own skills."""
    fig, axes = plt.subplots(1, len(panels), figsize=(4.5 * len(panels), 4.8), squeeze=False)
    for ax, panel in zip(axes[0], panels, strict=True):
        traj, alive, title = panel[:3]
        _draw_traces(ax, traj, alive, xy_dims, panel[3] if len(panel) > 3 else skills, title)
    _save(fig, path)


def plot_navigation(positions: np.ndarray, goals: np.ndarray, path: Path, title: str = "",
                    radius: float | None = None, arena: float | None = None) -> None:  # fmt: skip
    """Executed x-y trajectories (H+1, n, 2) with their goals (n, 2): one colour per goal (up to
    10 goals), else coloured by the goal's distance from the start (with a colour bar); ``arena``:
    the half-width of the point-mass's walls, drawn as a square border."""
    fig, ax = plt.subplots(figsize=(5, 5))
    goals = np.asarray(goals, float)
    dist = np.linalg.norm(goals, axis=-1)
    if len(goals) > 10:
        norm = plt.Normalize(dist.min(), max(dist.max(), dist.min() + 1e-9))
        colors = plt.cm.viridis(norm(dist))
        fig.colorbar(plt.cm.ScalarMappable(norm, "viridis"), ax=ax, label="goal distance (m)",
                     shrink=0.8)  # fmt: skip
    else:
        colors = plt.cm.tab10(np.arange(len(goals)) % 10)
    if arena:
        ax.add_patch(plt.Rectangle((-arena, -arena), 2 * arena, 2 * arena, fill=False, ec="0.3", lw=1.5,
                                   label=f"arena [-{arena:g}, {arena:g}]^2"))  # fmt: skip
    for i, g in enumerate(goals):
        ax.plot(positions[:, i, 0], positions[:, i, 1], color=colors[i], lw=1.5)
        ax.plot(*g, "*", color=colors[i], ms=14, mec="k")
        if radius:
            ax.add_patch(plt.Circle(g, radius, color=colors[i], alpha=0.15))
    ax.plot([0], [0], "k+", ms=10)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.set_title(title)
    if arena:
        ax.legend(fontsize=7, loc="upper right")
    _save(fig, path)


def plot_points(x: np.ndarray, curves: dict[str, tuple[np.ndarray, np.ndarray]], path: Path,
                xlabel: str, ylabel: str, title: str = "", joined: bool = False) -> None:  # fmt: skip
    """Points with error bars: curves = {label: (mean, err)} over x, each series shifted a little
    sideways so that the bars do not hide each other. ``joined``: also draw lines between the
    points (for an x that is a continuum, e.g. the distance sweep's goal distances)."""
    fig, ax = plt.subplots(figsize=(5.5, 4))
    x = np.asarray(x, float)
    step = np.min(np.diff(x)) if len(x) > 1 else 1.0
    for i, (label, (mean, err)) in enumerate(curves.items()):
        shift = (i - (len(curves) - 1) / 2) * 0.06 * step
        ax.errorbar(x + shift, mean, yerr=err, fmt="o-" if joined else "o", ms=4, capsize=3, label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path)


def plot_bands(x: np.ndarray | None, curves: dict[str, tuple[np.ndarray, ...]], path: Path,
               xlabel: str, ylabel: str, title: str = "", hlines: dict[str, float] | None = None) -> None:
    """Lines with a shaded confidence band: curves = {label: (mean, lo, hi)} over x, or, with
    ``x=None``, {label: (x, mean, lo, hi)} each over its own x; dashed horizontal reference lines
    {label: y}."""
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, curve in curves.items():
        cx, mean, lo, hi = curve if x is None else (x, *curve)
        ax.plot(cx, mean, "o-", label=label, ms=3)
        ax.fill_between(cx, lo, hi, alpha=0.2)
    for i, (label, y) in enumerate((hlines or {}).items()):
        ax.axhline(y, ls="--", color=plt.cm.Dark2(i), label=f"{label} ({y:.2f})")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path)


def plot_bars_and_curve(bars: dict[str, tuple[float, float, float]],
                        curve: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], line: float, path: Path,
                        title: str, curve_xlabel: str) -> None:  # fmt: skip
    """Paper fig. 7: left, bars {label: (mean, lo, hi)} with CI whiskers; right, a curve
    (x, mean, lo, hi) with its band and a dashed reference ``line`` (DADS-c)."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    labels = list(bars)
    mean = np.array([bars[k][0] for k in labels], float)
    err = np.abs(np.array([[bars[k][1] for k in labels], [bars[k][2] for k in labels]], float) - mean)
    err = np.where(np.isfinite(err), err, 0.0)  # no interval (too few seeds): no whisker
    a.bar(labels, mean, yerr=err, capsize=4, color=[plt.cm.tab10(i) for i in range(len(labels))])
    a.set_ylabel("Delta (lower is better)")
    a.set_title(title, fontsize=9)
    a.grid(alpha=0.3, axis="y")
    x, m, lo, hi = curve
    b.plot(x, m, "o-", ms=3, label="SO-MBRL")
    b.fill_between(x, lo, hi, alpha=0.2)
    b.axhline(line, ls="--", color=plt.cm.tab10(0), label=f"DADS-c zero-shot ({line:.2f})")
    b.set_xlabel(curve_xlabel)
    b.set_ylabel("Delta on its goal")
    b.grid(alpha=0.3)
    b.legend(fontsize=8)
    _save(fig, path)


def plot_heatmap(values: np.ndarray, extent: tuple[float, float, float, float], path: Path,
                 xlabel: str, ylabel: str, label: str, title: str = "",
                 cmap: str = "hsv") -> None:  # fmt: skip
    """An image of values[row=y, col=x] over extent (x0, x1, y0, y1) with a colour bar."""
    fig, ax = plt.subplots(figsize=(5, 4.3))
    im = ax.imshow(values, origin="lower", extent=extent, cmap=cmap, aspect="auto")
    fig.colorbar(im, ax=ax, label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    _save(fig, path)


def plot_skill_ends_polar(angle: np.ndarray, distance: np.ndarray, hue: np.ndarray, path: Path,
                          title: str = "", sectors: int = 16, radius: float = 5.0) -> None:  # fmt: skip
    """Where skills end, seen from their start: one dot per skill at its heading ``angle``
    (radians, counter-clockwise from +x) and ``distance``, coloured by ``hue`` in [0, 1) (hsv);
    the ``sectors`` heading sectors as spokes, shaded where some skill ends ``radius`` or further
    out, and the ``radius`` circle dashed."""
    angle, distance = np.asarray(angle, float), np.asarray(distance, float)
    fig = plt.figure(figsize=(5.2, 5.2))
    ax = fig.add_subplot(projection="polar")
    width = 2 * np.pi / sectors
    top = max(float(distance.max(initial=0.0)) * 1.08, radius * 1.2)
    hit = np.mod(angle, 2 * np.pi) // width
    for k in range(sectors):
        covered = bool(np.any((hit == k) & (distance >= radius)))
        ax.bar(k * width, top, width=width, bottom=0.0, align="edge", edgecolor="0.7", lw=0.5,
               color="tab:green" if covered else "tab:red", alpha=0.08 if covered else 0.18)  # fmt: skip
    ax.plot(np.linspace(0, 2 * np.pi, 200), np.full(200, radius), "k--", lw=0.8, label=f"{radius:g} m")
    ax.scatter(angle, distance, c=plt.cm.hsv(np.asarray(hue, float)), s=10, edgecolors="none")
    ax.set_ylim(0, top)
    ax.set_title(title, fontsize=9)
    ax.legend(loc="lower left", fontsize=7, bbox_to_anchor=(-0.1, -0.1))
    _save(fig, path)


def plot_along_curve(xs: dict[str, np.ndarray], curves: dict[str, tuple[np.ndarray, np.ndarray]],
                     floor: np.ndarray | None, path: Path, title: str = "") -> None:  # fmt: skip
    """Navigation along a training run: one row of panels per x axis ``xs`` {label: x} (e.g. env
    steps, training hours), Delta on the left and the fraction of episodes that reached the goal
    on the right, one line per curve {label: (delta, reached)}; ``floor`` (the Delta that the
    skills' speed allows at best) dashed on the Delta panels."""
    fig, axes = plt.subplots(len(xs), 2, figsize=(10, 3.6 * len(xs)), squeeze=False)
    for row, (xlabel, x) in zip(axes, xs.items(), strict=True):
        for label, (delta, reached) in curves.items():
            row[0].plot(x, delta, "o-", ms=3, label=label)
            row[1].plot(x, reached, "o-", ms=3, label=label)
        if floor is not None:
            row[0].plot(x, floor, "k--", lw=0.8, label="speed floor")
        row[0].set_ylabel("Delta (lower is better)")
        row[1].set_ylabel("reached (fraction of episodes)")
        row[1].set_ylim(-0.05, 1.05)
        for ax in row:
            ax.set_xlabel(xlabel)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
    axes[0][0].set_title(title, fontsize=9)
    _save(fig, path)
