"""The wheel must contain every package folder: pyproject lists them explicitly."""

from __future__ import annotations

from pathlib import Path

import tomllib

ROOT = Path(__file__).resolve().parents[1]
TOP_LEVEL = {
    "service": "seg2reg.service",
    "data": "seg2reg.data",
    "evaluation": "seg2reg.evaluation",
    "model": "seg2reg.model",
    "cli": "seg2reg.cli",
}


def _package_folders() -> set[str]:
    names = set()
    for folder, dotted in TOP_LEVEL.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            relative = init.parent.relative_to(ROOT / folder).parts
            names.add(".".join((dotted, *relative)))
    return names


def test_every_package_folder_is_listed_in_pyproject() -> None:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    listed = set(config["tool"]["setuptools"]["packages"])
    assert listed == _package_folders()
