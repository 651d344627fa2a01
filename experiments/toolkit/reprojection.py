"""Reprojection study (paper Figs. 3-6): GPLVM vs MI-GPLVM on train/validation splits.

For each split the models are fitted on the training demos; every demo (training, or validation
projected into the latent space with :meth:`MIGPLVM.project`) is decoded back to a trajectory.
Trajectory error: the mean over time of ||reprojected_t - demo_t|| (m). Reward error:
|R(reprojected) - R(demo)| of the commanded reprojection (Eq. 18), shown as log10.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import torch

from torchlatent.cli.config import dump_config
from torchlatent.cli.runner import load_demos, make_task
from torchlatent.models.latent_model import fit_latent_model
from torchlatent.runtime import seeded, torch_threads

WEIGHTINGS = {"gplvm": "none", "mi-gplvm": "sqrt"}
COLUMNS = ("split", "model", "set", "demo", "trajectory_error_m", "reward_error", "log10_reward_error")
# This study's own config section, declared to the package's config loader (load_config(sections=...)).
SECTION = {"reprojection": {"n_splits": 10, "train_fraction": 0.7}}


def reprojection_rows(config: dict) -> list[dict]:
    """Per-trajectory errors of both models over ``reprojection.n_splits`` random splits."""
    n_splits, train_fraction = config["reprojection"]["n_splits"], config["reprojection"]["train_fraction"]
    if not 0 < train_fraction < 1:
        raise ValueError(f"config key 'reprojection.train_fraction' must lie in (0, 1), got {train_fraction!r}")
    task = make_task(config)
    demos = load_demos(config, task)
    rewards = torch.tensor([task.reward(d) for d in demos], dtype=torch.float64)
    n_train = int(round(train_fraction * len(demos)))
    m = config["method"]
    rows = []
    with torch_threads(), seeded(config["seed"]):
        generator = torch.Generator().manual_seed(config["seed"])
        for split in range(n_splits):
            order = torch.randperm(len(demos), generator=generator)
            sets = {"train": order[:n_train], "validation": order[n_train:]}
            for name, weighting in WEIGHTINGS.items():
                model = fit_latent_model(demos[sets["train"]], rewards[sets["train"]],
                                         latent_dim=m["mi_gplvm"]["latent_dim"], weighting=weighting,
                                         n_basis=m["n_basis"], mi_floor=m["mi_gplvm"]["mi_floor"])
                latent = {"train": model.gplvm.latent,
                          "validation": model.gplvm.project(model.promp.weights(demos[sets["validation"]]))}
                for set_name, idx in sets.items():
                    _, paths = model.decode(latent[set_name])
                    for path, i in zip(paths, idx.tolist()):
                        traj_err = (path - demos[i]).norm(dim=-1).mean().item()
                        reward_err = abs(task.reward(path) - rewards[i].item())
                        rows.append({"split": split, "model": name, "set": set_name, "demo": i,
                                     "trajectory_error_m": traj_err, "reward_error": reward_err,
                                     "log10_reward_error": math.log10(max(reward_err, 1e-300))})
    return rows


def summarise_rows(rows: list[dict]) -> dict:
    """Median errors per model and set."""
    summary = {}
    for model in WEIGHTINGS:
        for set_name in ("train", "validation"):
            sel = [r for r in rows if r["model"] == model and r["set"] == set_name]
            traj = torch.tensor([r["trajectory_error_m"] for r in sel])
            rew = torch.tensor([r["reward_error"] for r in sel])
            summary[f"{model}/{set_name}"] = {"median_trajectory_error_m": traj.median().item(),
                                              "median_reward_error": rew.median().item(),
                                              "median_log10_reward_error": rew.log10().median().item()}
    return summary


def plot_rows(rows: list[dict], path: Path) -> None:
    """Four panels like Figs. 3-6: trajectory and log10 reward error, training and validation."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(9, 6.5))
    for col, set_name in enumerate(("train", "validation")):
        for row, (key, label) in enumerate((("trajectory_error_m", "trajectory error (m)"),
                                             ("log10_reward_error", "log10 reward error"))):
            ax = axes[row][col]
            data = [[r[key] for r in rows if r["model"] == m and r["set"] == set_name] for m in WEIGHTINGS]
            ax.boxplot(data)
            ax.set_xticks([1, 2], list(WEIGHTINGS))
            ax.set_title(f"{set_name}: {label}")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def run_reprojection_study(config: dict) -> dict:
    """Run the study, write reprojection.csv, summary.json and reprojection.png to ``output.dir``."""
    out = Path(config["output"]["dir"])
    out.mkdir(parents=True, exist_ok=True)
    dump_config(config, out / "config.yaml")
    rows = reprojection_rows(config)
    with (out / "reprojection.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    summary = summarise_rows(rows)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    plot_rows(rows, out / "reprojection.png")
    return summary
