"""Record of a learning run: one entry per executed rollout."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import torch

from torchlatent._checks import DTYPE

TENSOR_FIELDS = ("point", "weights", "executed", "commanded")


@dataclass
class RolloutRecord:
    """One rollout of the loop.

    Attributes:
        rollout: index over seed and search rollouts, from 0.
        phase: ``"seed"`` (reprojected demonstration) or ``"search"`` (chosen by UCB).
        point: the point the method chose in its search space (its ``Proposal.point``): (Q,) for the latent methods,
            (D,) weights for the baselines that search the weights directly.
        weights: (D,) decoded ProMP weights.
        executed: (T, r) executed trajectory.
        commanded: (T, r) trajectory sent to the task (the ProMP trajectory of ``weights``).
        reward: its reward.
        wall_time: seconds since the start of the run when the rollout finished.
        info: task extras such as ``distance_m``.
    """

    rollout: int
    phase: str
    point: torch.Tensor
    weights: torch.Tensor
    executed: torch.Tensor
    commanded: torch.Tensor
    reward: float
    wall_time: float
    info: dict = field(default_factory=dict)


@dataclass
class History:
    """Everything a run did, in order.

    Attributes:
        demo_rewards: (N,) rewards of the demonstrations.
        mi: (D,) mutual information of each weight with the reward (latent methods only).
        demo_latent: (N, Q) latent points of the demonstrations (latent methods only).
        records: the rollouts.
        model: the fitted :class:`torchlatent.LatentModel` of a latent run (not saved by ``save``;
            use :func:`torchlatent.save_checkpoint`).
        surrogate: the run's :class:`torchlatent.BayesianOptimizer`, likewise.
        direction: ``"maximize"``, or ``"minimize"`` for a run whose rewards are costs (the
            rewards are kept as the task returned them; :meth:`best` is then the lowest).
    """

    demo_rewards: torch.Tensor
    mi: torch.Tensor | None = None
    demo_latent: torch.Tensor | None = None
    records: list[RolloutRecord] = field(default_factory=list)
    model: object | None = field(default=None, repr=False, compare=False)
    surrogate: object | None = field(default=None, repr=False, compare=False)
    direction: str = "maximize"

    @property
    def rewards(self) -> torch.Tensor:
        """(n_rollouts,) rewards in rollout order."""
        return torch.tensor([r.reward for r in self.records], dtype=DTYPE)

    def best(self) -> RolloutRecord:
        """The rollout with the highest reward (the lowest for ``direction="minimize"``)."""
        if not self.records:
            raise ValueError("the history holds no rollouts")
        sign = 1.0 if self.direction == "maximize" else -1.0
        return max(self.records, key=lambda r: sign * r.reward)

    def to_records(self) -> list[dict]:
        """One flat dict per rollout: rollout, phase, reward, wall_time and the info entries."""
        return [
            {"rollout": r.rollout, "phase": r.phase, "reward": r.reward, "wall_time": r.wall_time, **r.info}
            for r in self.records
        ]

    def save(self, path) -> None:
        """Write the whole history as JSON."""
        payload = {
            "demo_rewards": self.demo_rewards.tolist(),
            "mi": None if self.mi is None else self.mi.tolist(),
            "demo_latent": None if self.demo_latent is None else self.demo_latent.tolist(),
            "direction": self.direction,
            "records": [
                {**asdict(r), **{k: getattr(r, k).tolist() for k in TENSOR_FIELDS}}
                for r in self.records
            ],
        }
        Path(path).write_text(json.dumps(payload))

    @classmethod
    def load(cls, path) -> "History":
        """Read a history written by :meth:`save` (also by versions <= 0.2, whose records name
        the point ``latent``)."""
        payload = json.loads(Path(path).read_text())
        as_t = lambda x: None if x is None else torch.tensor(x, dtype=DTYPE)
        records = []
        for r in payload["records"]:
            r = {("point" if k == "latent" else k): v for k, v in r.items()}
            records.append(RolloutRecord(**{**r, **{k: as_t(r[k]) for k in TENSOR_FIELDS}}))
        return cls(as_t(payload["demo_rewards"]), as_t(payload["mi"]), as_t(payload["demo_latent"]), records,
                   direction=payload.get("direction", "maximize"))
