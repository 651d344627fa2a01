"""Every built-in method's history on a small fixed run, against rows stored before a refactor.

``data/method_histories.json`` holds, per method, each rollout's phase, its reward (float.hex) and
the SHA-256 of its float64 weights. A change that alters any method's behaviour fails here; one
that means to must regenerate the file (``python tests/integration/test_method_histories.py``) and
say why in its commit.
"""

import hashlib
import json
import sys
from pathlib import Path

import pytest
import torch

from torchlatent import optimize
from torchlatent.tasks import PointReachTask

STORED = Path(__file__).parent / "data" / "method_histories.json"
OPTIONS = {"mi-gplvm": {"latent_dim": 2}, "gplvm": {"latent_dim": 2}, "mi-gplvm-adaptive": {"latent_dim": 2},
           "reps": {"batch": 3}}


def rows(method: str) -> list[dict]:
    task = PointReachTask(target=(0.5, 0.0, -0.02))
    demos = task.demonstrations(12, seed=0)
    history = optimize(task, demos, method=method, budget=4, n_seed=3, seed=7, n_basis=5, progress=False,
                       **OPTIONS.get(method, {}))
    return [{"phase": r.phase, "reward": r.reward.hex(),
             "weights": hashlib.sha256(r.weights.to(torch.float64).numpy().tobytes()).hexdigest()}
            for r in history.records]


@pytest.mark.parametrize("method", sorted(json.loads(STORED.read_text())))
def test_history_is_the_stored_one(method):
    assert rows(method) == json.loads(STORED.read_text())[method]


if __name__ == "__main__":
    stored = {name: rows(name) for name in sorted(json.loads(STORED.read_text()))}
    STORED.write_text(json.dumps(stored, indent=1) + "\n")
    sys.exit(0)
