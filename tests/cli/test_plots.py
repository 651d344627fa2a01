"""The run's latent figure: colour bars whose tick labels are few and never overlap."""

import pytest
import torch

from torchlatent.bo.optimizer import BayesianOptimizer
from torchlatent.cli.plots import latent_figure, plot_latent
from torchlatent.study.history import History, RolloutRecord


def latent_history(q: int = 3, scale: float = 0.0123456):
    """A history of a 3-D latent run with rewards of many digits, and its surrogate."""
    generator = torch.Generator().manual_seed(0)
    latent = torch.rand(12, q, generator=generator, dtype=torch.float64) * 0.4 - 0.2
    rewards = -scale * (1 + (latent ** 2).sum(1) * 40)
    records = [RolloutRecord(k, "seed" if k < 3 else "search", latent[k], torch.zeros(5), torch.zeros(4, 3),
                             torch.zeros(4, 3), float(rewards[k]), 0.0) for k in range(6)]
    surrogate = BayesianOptimizer(torch.stack([latent.min(0).values, latent.max(0).values]))
    surrogate.observe(latent[:6], rewards[:6])
    return History(rewards, demo_latent=latent, records=records), surrogate


def tick_boxes(fig, ax):
    """Window boxes of the colour bar ``ax``'s drawn tick labels, along its long side."""
    renderer = fig.canvas.get_renderer()
    horizontal = ax.get_position().width > ax.get_position().height
    axis = ax.xaxis if horizontal else ax.yaxis
    low, high = sorted(axis.get_view_interval())
    boxes = []
    for tick in axis.get_major_ticks():
        if not low - 1e-12 <= tick.get_loc() <= high + 1e-12:
            continue
        for label in (tick.label1, tick.label2):
            if label.get_visible() and label.get_text():
                box = label.get_window_extent(renderer)
                boxes.append((box.x0, box.x1) if horizontal else (box.y0, box.y1))
    return sorted(boxes)


@pytest.mark.parametrize("scale", [0.0123456, 1.23456e-5, 123.456, 12345.6])
def test_latent_colour_bars_have_few_ticks_that_do_not_overlap(tmp_path, scale):
    history, surrogate = latent_history(scale=scale)
    fig = latent_figure(history, surrogate, score=float, label="reward")
    fig.canvas.draw()
    bars = fig.axes[3:]  # after the three panels: the demos' bar and one surrogate bar per panel
    assert len(bars) == 4
    for ax in bars:
        boxes = tick_boxes(fig, ax)
        assert 2 <= len(boxes) <= 7
        assert all(a[1] <= b[0] for a, b in zip(boxes, boxes[1:])), boxes  # no label overlaps the next
        labels = [t.get_text() for t in (ax.get_xticklabels() + ax.get_yticklabels()) if t.get_text()]
        assert max(len(text) for text in labels) <= 8, labels
    plot_latent(history, tmp_path / "latent.png", surrogate, score=float, label="reward")
    assert (tmp_path / "latent.png").stat().st_size > 0
