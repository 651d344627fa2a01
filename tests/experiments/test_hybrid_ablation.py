"""experiments/hybrid_ablation.py: every variant names options mi-gplvm-hybrid has, with valid values."""

import pytest
from hybrid_ablation import PEERS, VARIANTS, problem

from torchlatent import registry


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_every_variant_is_a_valid_set_of_hybrid_options(variant):
    registry()["mi-gplvm-hybrid"].check_options(VARIANTS[variant])  # unknown keys, bad values, bad pairs raise


def test_peers_are_registered_and_problems_known():
    assert set(PEERS) <= set(registry())
    with pytest.raises(SystemExit, match="unknown problem"):
        problem("T9")
