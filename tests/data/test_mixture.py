"""Real and rendered samples mixed at a set fraction."""

from __future__ import annotations

import pytest

from seg2reg.data.mixture import MixedSamples
from seg2reg.service.core.errors import InvalidParameterError


@pytest.mark.parametrize("fraction", [0.0, 0.25, 0.5, 0.3])
def test_the_share_of_rendered_items_is_exact_and_each_side_wraps(fraction: float) -> None:
    real, synthetic = [f"r{i}" for i in range(3)], [f"s{i}" for i in range(1000)]
    mixed = MixedSamples(real, synthetic, fraction, n=200)
    items = [mixed[i] for i in range(len(mixed))]
    rendered = [item for item in items if item.startswith("s")]
    assert len(rendered) == int(200 * fraction)
    assert rendered == synthetic[: len(rendered)]  # read in order, no repeats while they last
    reals = [item for item in items if item.startswith("r")]
    assert reals == [real[i % 3] for i in range(len(reals))]


def test_default_length_is_one_pass_over_the_real_set() -> None:
    assert len(MixedSamples(list(range(9)), list(range(5)), 0.25)) == 12


@pytest.mark.parametrize("fraction, real", [(1.0, [1]), (-0.1, [1]), (0.2, [])])
def test_bad_mixtures(fraction: float, real: list) -> None:
    with pytest.raises(InvalidParameterError):
        MixedSamples(real, [1], fraction)
