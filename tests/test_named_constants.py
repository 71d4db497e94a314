"""The paper's samples per ray (1024) and the "no wall" depth fraction (0.999) are named once; no
docstring quotes a previous model's figures.

Both live in ``seg2reg.service.core.geometry.raymarch``; every default and threshold reads them. The
source scan fails if a renderer grows a literal ``n_samples`` default again or a module writes
its own fraction of ``FAR_CANONICAL``.
"""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import pytest

from seg2reg.service.core.decoders import columns
from seg2reg.service.core.geometry import raymarch

ROOT = Path(__file__).resolve().parents[1]
PRODUCTION = ("service", "model", "data", "evaluation", "cli")


def _sources() -> list[Path]:
    return sorted(path for folder in PRODUCTION for path in (ROOT / folder).rglob("*.py"))


def _names(node: ast.AST) -> set[str]:
    return {n.id for n in ast.walk(node) if isinstance(n, ast.Name)} | {
        n.attr for n in ast.walk(node) if isinstance(n, ast.Attribute)
    }


def test_the_values_are_the_papers() -> None:
    assert raymarch.PAPER_SECONDARY_SAMPLES == 1024
    assert raymarch.NO_WALL_FRACTION == 0.999
    assert columns.OPEN_DEPTH == pytest.approx(0.999 * 16.0)


def test_the_renderers_default_to_the_named_sample_count() -> None:
    default = inspect.signature(raymarch.render_rays).parameters["n_samples"].default
    assert default == raymarch.PAPER_SECONDARY_SAMPLES
    pytest.importorskip("torch")
    from seg2reg.model import losses, render

    assert inspect.signature(render.render_rays).parameters["n_samples"].default == 1024
    assert losses.RenderingSettings().n_samples == 1024


def test_no_production_module_writes_either_number_again() -> None:
    offenders = []
    for path in _sources():
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.arguments):
                named = [*node.posonlyargs, *node.args][-len(node.defaults) :] if node.defaults else []
                pairs = [*zip(named, node.defaults), *zip(node.kwonlyargs, node.kw_defaults)]
                offenders += [
                    f"{path.name}:{d.lineno} n_samples={d.value}"
                    for a, d in pairs
                    if a.arg == "n_samples" and isinstance(d, ast.Constant)
                ]
            if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Mult):
                sides = (node.left, node.right)
                literal = any(isinstance(s, ast.Constant) and isinstance(s.value, float) for s in sides)
                if literal and "FAR_CANONICAL" in _names(node):
                    offenders.append(f"{path.name}:{node.lineno} a literal fraction of FAR_CANONICAL")
    assert offenders == []


def test_no_docstring_quotes_the_figures_of_a_previous_model() -> None:
    # Such figures go stale with the next model; measured figures live in docs/.
    stale = [
        f"{path.relative_to(ROOT)}:{number}"
        for path in _sources()
        for number, line in enumerate(path.read_text().splitlines(), 1)
        if "previous bundled" in line or "previous model" in line
    ]
    assert stale == []
