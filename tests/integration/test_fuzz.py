"""Property tests: no input makes the library hang, return NaN or raise an undocumented error."""

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from torchlatent import MIGPLVM, ProMP, mutual_information
from torchlatent.cli.config import ConfigError, load_config
from torchlatent.primitives.io import load_demonstrations

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, width=64)
shapes = st.tuples(st.integers(0, 8), st.integers(0, 12), st.integers(0, 4))


@given(arrays(np.float64, shapes, elements=floats))
def test_promp_fit(demos):
    try:
        W = ProMP(n_basis=4).fit(demos)
    except ValueError:
        return
    assert torch.isfinite(W).all()


@given(st.integers(4, 30).flatmap(lambda n: st.tuples(arrays(np.float64, (n, 3), elements=floats),
                                                      arrays(np.float64, (n,), elements=floats))))
def test_mutual_information(data):
    W, R = data
    for estimator in ("binned", "knn"):
        try:
            mi = mutual_information(W, R, estimator=estimator, n_permutations=3)
        except ValueError:
            continue
        assert torch.isfinite(mi).all() and (mi >= 0).all()


@given(st.integers(3, 14).flatmap(lambda n: st.tuples(arrays(np.float64, (n, 5), elements=finite),
                                                      arrays(np.float64, (n,), elements=finite, unique=True))),
       st.sampled_from(["sqrt", "linear", "none"]))
def test_gplvm_fit_and_decode(data, weighting):
    W, R = data
    try:
        gplvm = MIGPLVM(latent_dim=2, weighting=weighting, max_iter=30).fit(W, R)
    except ValueError:
        return
    assert torch.isfinite(gplvm.latent).all()
    assert torch.isfinite(gplvm.decode(gplvm.bounds)).all()


keys = st.sampled_from(["seed", "budget", "task.bowl", "task.n_demos", "task.name", "method.name",
                        "method.mi_gplvm.kappa", "method.mi_gplvm.latent_dim", "output.plots", "task.options", "nope",
                        "task.nope", "method"])
values = st.one_of(st.integers(-5, 100), st.floats(allow_nan=True), st.text(max_size=8), st.booleans(),
                   st.lists(st.floats(-1, 1), max_size=4))


@given(st.lists(st.tuples(keys, values), max_size=4))
def test_config_overrides(pairs):
    overrides = [f"{k}={v!r}" if isinstance(v, str) else f"{k}={v}" for k, v in pairs]
    try:
        config = load_config("experiments/configs/feeding.yaml", overrides)
    except ConfigError:
        return
    assert config["method"]["name"] in ("mi-gplvm", "gplvm", "reps", "cmaes", "bo-full")


@given(arrays(np.float64, shapes, elements=floats))
def test_loading_arrays(tmp_path, array):
    path = tmp_path / "d.npy"
    np.save(path, array)
    try:
        demos = load_demonstrations(path)
    except ValueError:
        return
    assert torch.isfinite(demos).all()


@pytest.mark.parametrize("scale", [1e-200, 1e150])
def test_gplvm_extreme_scales(scale):
    g = torch.Generator().manual_seed(0)
    W = torch.randn(20, 6, generator=g, dtype=torch.float64) * scale
    gplvm = MIGPLVM(latent_dim=2).fit(W, W[:, 0] / scale)
    assert torch.isfinite(gplvm.reprojection()).all()
