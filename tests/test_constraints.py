"""``constraints.txt`` pins every runtime dependency; the Dockerfile and CI install with it; the
``.dockerignore`` admits what the Dockerfile copies and nothing of the clone's history or outputs."""

from __future__ import annotations

import fnmatch
import re
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]


def _pins() -> dict[str, str]:
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        if line and not line.startswith("#"):
            name, version = line.split("==")
            pins[canonicalize_name(name)] = version
    return pins


def test_every_runtime_requirement_is_pinned_within_its_range() -> None:
    tomllib = pytest.importorskip("tomllib", reason="Python 3.11's tomllib reads pyproject.toml")
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    pins = _pins()
    for line in [*project["dependencies"], *project["optional-dependencies"]["mesh"]]:
        requirement = Requirement(line)
        if requirement.marker is not None and not requirement.marker.evaluate():
            continue
        name = canonicalize_name(requirement.name)
        assert name in pins, f"{name} is not in constraints.txt: run python .ci/freeze_constraints.py"
        assert requirement.specifier.contains(pins[name], prereleases=True), (name, pins[name])


def test_the_pins_are_exact_and_sorted() -> None:
    lines = [line for line in (ROOT / "constraints.txt").read_text().splitlines() if not line.startswith("#")]
    assert lines and all(re.fullmatch(r"[a-z0-9-]+==[\w.+!-]+", line) for line in lines), lines
    names = [line.split("==")[0] for line in lines]
    assert names == sorted(set(names))


def test_the_image_and_ci_install_with_the_constraints() -> None:
    dockerfile = (ROOT / "Dockerfile").read_text()
    assert re.search(r"^COPY [^\n]*constraints\.txt", dockerfile, re.MULTILINE)
    assert re.search(r"pip install -c constraints\.txt", dockerfile)
    ci = (ROOT / ".ci" / "run").read_text()
    installs = [line for line in ci.splitlines() if "pip install" in line and '".[' in line]
    assert installs and all("-c constraints.txt" in line for line in installs), installs


def _ignored(path: str, patterns: list[str]) -> bool:
    """Docker's rule: the last matching pattern wins; ``!`` re-admits (a folder admits what is in it)."""
    ignored = False
    for pattern in patterns:
        negated, body = pattern.startswith("!"), pattern.lstrip("!").rstrip("/")
        parts = path.split("/")
        prefixes = ["/".join(parts[: n + 1]) for n in range(len(parts))]
        matched = any(fnmatch.fnmatch(prefix, body) for prefix in prefixes)
        if body.startswith("**/"):
            matched = matched or any(fnmatch.fnmatch(part, body[3:]) for part in parts)
        if matched:
            ignored = not negated
    return ignored


@pytest.mark.parametrize(
    ("path", "ignored"),
    [
        (".git/HEAD", True),
        ("runs/default/model.onnx", True),
        ("out/layout.json", True),
        ("tests/conftest.py", True),
        ("docs/index.md", True),
        ("service/__pycache__/api.cpython-311.pyc", True),
        ("constraints.txt", False),
        ("service/assets/seg2reg-default.onnx", False),
    ],
)
def test_the_dockerignore_keeps_the_context_to_the_package(path: str, ignored: bool) -> None:
    patterns = [line.strip() for line in (ROOT / ".dockerignore").read_text().splitlines()]
    patterns = [line for line in patterns if line and not line.startswith("#")]
    assert _ignored(path, patterns) is ignored


def test_every_copied_path_is_in_the_build_context() -> None:
    patterns = [line.strip() for line in (ROOT / ".dockerignore").read_text().splitlines()]
    patterns = [line for line in patterns if line and not line.startswith("#")]
    copied = [
        source
        for line in (ROOT / "Dockerfile").read_text().splitlines()
        if line.startswith("COPY ")
        for source in line.split()[1:-1]
    ]
    assert "service" in copied and "pyproject.toml" in copied
    for source in copied:
        assert (ROOT / source).exists(), source
        assert not _ignored(source, patterns), source
