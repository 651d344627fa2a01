"""experiments/hybrid_ablation.py: every variant names options mi-gplvm-hybrid has, with valid values."""

import pytest
from hybrid_ablation import PEERS, VARIANTS, problem

from torchlatent import registry


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_every_variant_is_a_valid_set_of_hybrid_options(variant):
    cls = registry()["mi-gplvm-hybrid"]
    options = {**cls.defaults(), **VARIANTS[variant]}
    for key, value in VARIANTS[variant].items():
        assert key in cls.OPTIONS, f"{variant}: {key!r} is not an option of mi-gplvm-hybrid"
        cls.OPTIONS[key].check(cls.name, key, value)
    cls.check_ranges(options)


def test_peers_are_registered_and_problems_known():
    assert set(PEERS) <= set(registry())
    with pytest.raises(SystemExit, match="unknown problem"):
        problem("T9")
