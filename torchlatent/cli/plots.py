"""Figures of a run: learning curve (paper Figs. 8-9), 3-D paths (Fig. 7), latent space."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402
from matplotlib.ticker import MaxNLocator, ScalarFormatter  # noqa: E402

from torchlatent.study.history import History  # noqa: E402
from torchlatent.tasks.feeding_reward import neg_log10_score  # noqa: E402

PHASE_COLOURS = {"demo": "tab:green", "seed": "tab:orange", "search": "tab:blue"}


def plot_learning_curve(history: History, path: Path, title: str = "", score=neg_log10_score,
                        label: str = "-log10(-R)") -> None:
    """``score`` (default -log10(-R)) of the demos' rewards, then of every rollout in order."""
    fig, ax = plt.subplots(figsize=(7, 3.5))
    n_demo = len(history.demo_rewards)
    ax.scatter(range(n_demo), [score(r) for r in history.demo_rewards.tolist()], s=12,
               c=PHASE_COLOURS["demo"], label="demonstrations")
    for phase in ("seed", "search"):
        rows = [r for r in history.records if r.phase == phase]
        ax.scatter([n_demo + r.rollout for r in rows], [score(r.reward) for r in rows], s=12,
                   c=PHASE_COLOURS[phase], label=f"{phase} rollouts")
    if score is neg_log10_score:
        ax.axhline(4.0, color="grey", lw=0.8, ls="--", label="1 cm")
    ax.set_xlabel("sample")
    ax.set_ylabel(label)
    ax.set_title(title)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_paths_3d(demos: torch.Tensor, path: Path, best: list[torch.Tensor] = (), target=None,
                  title: str = "") -> None:
    """Demonstrations (grey) and the best executed paths (red, best darkest) in 3-D, with the target."""
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    for demo in demos:
        ax.plot(*demo.T.numpy(), color="grey", lw=0.6, alpha=0.6)
        ax.scatter(*demo[0].numpy(), color="tab:green", s=4)
    for rank, executed in enumerate(best):
        ax.plot(*executed.T.numpy(), color="tab:red", lw=2.0 - 0.5 * rank, alpha=1.0 - 0.25 * rank,
                label="best rollouts" if rank == 0 else None)
    if target is not None:
        ax.scatter(*torch.as_tensor(target).numpy(), color="k", s=40, marker="*", label="bowl centre")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(title)
    if best or target is not None:
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_latent(history: History, path: Path, surrogate=None, score=neg_log10_score,
                label: str = "-log10(-R)") -> None:
    """2-D projections of the latent box: demos coloured by reward score, rollouts on top, and
    (given the run's :class:`BayesianOptimizer`) the surrogate's mean reward on the slice through the best
    point as grey contours (:func:`latent_figure`)."""
    fig = latent_figure(history, surrogate, score, label)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def latent_figure(history: History, surrogate=None, score=neg_log10_score, label: str = "-log10(-R)"):
    """The figure of :func:`plot_latent`: one panel per pair of latent axes (at most 3), then the
    colour bars (demos' score; under each panel the surrogate's mean), whose ticks are few
    (:func:`tidy_colorbar`) so that their labels never overlap."""
    X = history.demo_latent
    q = X.shape[1]
    pairs = [(i, j) for i in range(q) for j in range(i + 1, q)][:3] or [(0, 0)]
    fig, axes = plt.subplots(1, len(pairs), figsize=(5 * len(pairs), 4), squeeze=False, layout="constrained")
    demo_scores = [score(r) for r in history.demo_rewards.tolist()]
    for ax, (i, j) in zip(axes[0], pairs):
        if surrogate is not None and i != j:
            _surrogate_slice(ax, surrogate, history.best().point, i, j, 1.0 if history.direction == "maximize"
                             else -1.0)
        sc = ax.scatter(X[:, i], X[:, j], c=demo_scores, cmap="viridis", s=18, label="demos")
        for phase, marker in (("seed", "s"), ("search", "x")):
            chosen = [r.point for r in history.records if r.phase == phase]
            pts = torch.stack(chosen or [torch.full((q,), float("nan"))])
            ax.scatter(pts[:, i], pts[:, j], marker=marker, c=PHASE_COLOURS[phase], s=22, label=phase)
        best = history.best().point
        ax.scatter(best[i], best[j], marker="*", c="tab:red", s=120, label="best")
        ax.set_xlabel(f"x{i}")
        ax.set_ylabel(f"x{j}")
    tidy_colorbar(fig.colorbar(sc, ax=axes[0].tolist(), label=f"{label} of demos"), ticks=6)
    axes[0][0].legend(fontsize=7, loc="best")
    return fig


def tidy_colorbar(colorbar, ticks: int = 4):
    """At most ``ticks`` + 1 ticks on ``colorbar``, at round values, with short labels: values
    below 1e-3 or from 1e4 on are written once as a power of ten at the end of the bar and as
    ``-2.4`` at the ticks (``-2.4e-05`` at each tick would overlap the next). A contour plot's
    colour bar would otherwise get a tick, and a long label, at each of its levels."""
    formatter = ScalarFormatter()
    formatter.set_powerlimits((-3, 4))
    colorbar.locator = MaxNLocator(nbins=ticks)
    colorbar.formatter = formatter
    colorbar.update_ticks()
    return colorbar


def _surrogate_slice(ax, surrogate, through: torch.Tensor, i: int, j: int, sign: float = 1.0, n: int = 40) -> None:
    """The surrogate's mean on the (i, j) slice through ``through``, in the task's sign (the
    surrogate models ``sign * reward``)."""
    low, high = surrogate.bounds
    gi = torch.linspace(low[i].item(), high[i].item(), n, dtype=torch.float64)
    gj = torch.linspace(low[j].item(), high[j].item(), n, dtype=torch.float64)
    grid = through.repeat(n * n, 1)
    mesh_i, mesh_j = torch.meshgrid(gi, gj, indexing="xy")
    grid[:, i], grid[:, j] = mesh_i.reshape(-1), mesh_j.reshape(-1)
    mean, _ = surrogate.predict(grid)
    contours = ax.contourf(mesh_i.numpy(), mesh_j.numpy(), (sign * mean).reshape(n, n).numpy(), levels=12,
                           cmap="Greys_r" if sign > 0 else "Greys", alpha=0.5)
    tidy_colorbar(ax.figure.colorbar(contours, ax=ax, label="surrogate mean reward", location="bottom", shrink=0.8))


def plot_run(plots: Path, history: History, task, demos: torch.Tensor) -> list[Path]:
    """Write the run's figures into the folder ``plots``; returns their paths.

    Rewards are shown as -log10(-R) for tasks that declare the ``score`` metric (Eq. 18 tasks),
    as they are otherwise."""
    plots = Path(plots)
    plots.mkdir(exist_ok=True)
    paths = [plots / "learning_curve.png"]
    scored = "score" in getattr(task, "metric_names", ())
    style = {"score": neg_log10_score, "label": "-log10(-R)"} if scored else {"score": float, "label": "reward"}
    plot_learning_curve(history, paths[0], **style)
    to_ee = getattr(task, "ee_path", None)  # joint-space tasks map trajectories to ee paths
    if to_ee is not None or demos.shape[-1] == 3:
        to_ee = to_ee or (lambda path: path)
        paths.append(plots / "paths_3d.png")
        target = getattr(task, "bowl", getattr(task, "target", None))
        sign = 1.0 if history.direction == "maximize" else -1.0
        best = sorted(history.records, key=lambda r: sign * r.reward, reverse=True)[:3]
        plot_paths_3d(torch.stack([to_ee(d) for d in demos]), paths[-1], best=[to_ee(r.executed) for r in best],
                      target=target)
    if history.demo_latent is not None:
        paths.append(plots / "latent.png")
        plot_latent(history, paths[-1], history.surrogate, **style)
    return paths

