"""The decoders' loss records share one ``as_floats``: the training log's metric names stay what
each decoder has always logged (``loss`` and ``loss_<term>``, in this order)."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from seg2reg.model.decoders.horizonnet import HorizonNetLosses
from seg2reg.model.decoders.led2 import Led2Losses
from seg2reg.model.losses import DecoderLosses, Seg2RegLosses


@pytest.mark.parametrize(
    ("record", "expected"),
    [
        (
            Seg2RegLosses(torch.tensor(1.5), torch.tensor(0.25), torch.tensor(2.0), torch.tensor(0.75)),
            {"loss": 1.5, "loss_primary": 0.25, "loss_secondary": 2.0, "loss_segmentation": 0.75},
        ),
        (
            HorizonNetLosses(torch.tensor(3.0), torch.tensor(0.5), torch.tensor(2.5)),
            {"loss": 3.0, "loss_boundary": 0.5, "loss_corner": 2.5},
        ),
        (
            Led2Losses(torch.tensor(0.125), torch.tensor(0.125), torch.tensor(0.0625)),
            {"loss": 0.125, "loss_layout_depth": 0.125, "loss_boundary": 0.0625},
        ),
    ],
)
def test_as_floats_names_every_term_in_order(record: DecoderLosses, expected: dict[str, float]) -> None:
    floats = record.as_floats()
    assert list(floats) == list(expected) and floats == expected
    assert all(type(value) is float for value in floats.values())


def test_as_floats_detaches_tensors_that_need_gradients() -> None:
    weight = torch.tensor(2.0, requires_grad=True)
    term = weight * 3.0
    assert HorizonNetLosses(term + 1.0, term, weight).as_floats() == {
        "loss": 7.0,
        "loss_boundary": 6.0,
        "loss_corner": 2.0,
    }
