"""Every built-in method's history on a small fixed run, against rows stored before a refactor.

``data/method_histories.json`` holds, per platform and method, each rollout's phase, its reward
(float.hex) and the SHA-256 of its float64 weights. A change that alters any method's behaviour
fails here; one that means to must record the rows again (``python
tests/integration/test_method_histories.py``) and say why in its commit.

The rows are bit-exact, and the bits depend on the platform: the CPU's vendor and the
instruction set torch's and MKL's kernels dispatch on, and the numerical libraries' versions
(measured: the same code on an AMD EPYC gives rewards 1e-14 apart in the seed trials and apart
in the third digit after a few GP fits). So rows are stored per :func:`platform_key`, a run on a
platform with none stored is skipped, and the script adds the current platform's rows.
"""

import hashlib
import json
import platform
import sys
from importlib.metadata import version
from pathlib import Path

import pytest
import torch

from torchlatent import optimize
from torchlatent.tasks import PointReachTask

STORED = Path(__file__).parent / "data" / "method_histories.json"
METHODS = ("bo-full", "cmaes", "gplvm", "mi-gplvm", "mi-gplvm-adaptive", "mi-gplvm-hybrid", "reps", "turbo-full")
OPTIONS = {"mi-gplvm": {"latent_dim": 2}, "gplvm": {"latent_dim": 2}, "mi-gplvm-adaptive": {"latent_dim": 2},
           "mi-gplvm-hybrid": {"latent_dim": 2}, "reps": {"batch": 3}}
LIBRARIES = ("torch", "numpy", "scipy", "gpytorch", "botorch", "linear_operator")


def platform_key() -> str:
    """What the rows' bits depend on: machine, CPU vendor, torch's CPU capability, library versions."""
    vendor = "unknown"
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        vendor = next((line.split(":")[1].strip() for line in cpuinfo.read_text().splitlines()
                       if line.startswith("vendor_id")), vendor)
    parts = [platform.machine(), vendor, torch.backends.cpu.get_cpu_capability()]
    return " ".join(parts + [f"{name}=={version(name)}" for name in LIBRARIES])


def rows(method: str) -> list[dict]:
    task = PointReachTask(target=(0.5, 0.0, -0.02))
    demos = task.demonstrations(12, seed=0)
    history = optimize(task, demos, method=method, budget=4, n_seed=3, seed=7, n_basis=5, progress=False,
                       **OPTIONS.get(method, {}))
    return [{"phase": r.phase, "reward": r.reward.hex(),
             "weights": hashlib.sha256(r.weights.to(torch.float64).numpy().tobytes()).hexdigest()}
            for r in history.records]


def stored() -> dict:
    return json.loads(STORED.read_text()) if STORED.exists() else {}


def test_every_built_in_method_has_stored_rows():
    table = stored()
    assert table and all(set(by_method) == set(METHODS) for by_method in table.values())


@pytest.mark.parametrize("method", METHODS)
def test_history_is_the_stored_one(method):
    here = stored().get(platform_key())
    if here is None:
        pytest.skip(f"no rows stored for this platform ({platform_key()}); record them with "
                    "python tests/integration/test_method_histories.py before a change to compare against")
    assert rows(method) == here[method]


if __name__ == "__main__":
    table = stored()
    table[platform_key()] = {name: rows(name) for name in METHODS}
    STORED.write_text(json.dumps(table, indent=1, sort_keys=True) + "\n")
    print(f"rows of {len(METHODS)} methods stored for {platform_key()}")
    sys.exit(0)
