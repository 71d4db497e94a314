"""The dataset registry checks each option's type before a loader sees it: a wrong type was a
traceback from inside the loader, or worse a silent wrong answer (ZInD's ``primary_only: "false"``,
a non-empty string, kept only the primary panoramas: 13 where ``false`` gives 26)."""

from __future__ import annotations

from pathlib import Path

import pytest

from seg2reg.data.errors import DatasetError
from seg2reg.data.registry import build_dataset
from seg2reg.service.core.errors import InvalidParameterError

PAINTED = {"kind": "painted", "options": {"n": 4}}


@pytest.mark.parametrize(
    ("kind", "options", "message"),
    [
        ("painted", {"seed": "x"}, "option 'seed' must be int, got 'x'"),
        ("painted", {"n": 3.7}, "option 'n' must be int, got 3.7"),
        ("painted", {"n": True}, "option 'n' must be int, got True"),
        ("generator", {"synth": 3}, "option 'synth' must be Mapping"),
        ("mixture", {"real": PAINTED, "synthetic": PAINTED, "synthetic_fraction": "lots"}, "must be float"),
        ("mixture", {"real": PAINTED, "synthetic": PAINTED, "n": "many"}, "option 'n' must be Optional[int]"),
        ("zind", {"root": 5}, "option 'root' must be Union[str, Path], got 5"),
        ("zind", {"root": "x", "layout": "weird"}, "option 'layout' must be Literal['raw', 'complete', 'visible']"),
        ("zind", {"root": "x", "primary_only": "false"}, "option 'primary_only' must be bool, got 'false'"),
        ("labelled", {"root": "x", "holdout_fraction": "half"}, "option 'holdout_fraction' must be float"),
    ],
)
def test_an_option_of_the_wrong_type_is_a_bad_option(kind: str, options: dict, message: str) -> None:
    with pytest.raises(InvalidParameterError, match=message.replace("[", r"\[").replace("]", r"\]")):
        build_dataset(kind, options, 64)


def test_options_of_the_right_type_are_taken(tmp_path: Path) -> None:
    """An int where a float is asked for, a path as a str or a Path, None for an optional."""
    assert len(build_dataset("painted", {"n": 3, "seed": 2}, 64)) == 3
    mixed = build_dataset("mixture", {"real": PAINTED, "synthetic": PAINTED, "synthetic_fraction": 0, "n": None}, 64)
    assert len(mixed) == 4
    with pytest.raises(DatasetError, match="no zind_data.json"):  # past the option checks, to the loader
        build_dataset("zind", {"root": tmp_path, "partition": None}, 64)
