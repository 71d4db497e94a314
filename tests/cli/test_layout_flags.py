"""``predict`` and ``batch`` take the same layout-engine flags, declared once, and build one
``LayoutOptions`` from them."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import pytest
import typer
from typer.main import get_command
from typer.testing import CliRunner

from seg2reg.cli.layout_flags import LAYOUT_FLAGS, layout_options, with_layout_flags
from seg2reg.cli.main import app
from seg2reg.service.core.options import LayoutOptions

FLAGS = {
    "--camera-height",
    "--secondary",
    "--views",
    "--plan-source",
    "--include-primary",
    "--simplify",
    "--polygon",
    "--align",
    "--model",
}


def _options(command: str) -> dict[str, Any]:
    """The command's click parameters by long flag (typer's own click types)."""
    group: Any = get_command(app)
    return {name: p for p in group.commands[command].params for name in p.opts if name.startswith("--")}


def test_both_commands_have_every_flag_with_the_same_default_and_help() -> None:
    predict, batch = _options("predict"), _options("batch")
    assert FLAGS <= set(predict) and FLAGS <= set(batch)
    for flag in FLAGS:
        assert (predict[flag].default, predict[flag].help) == (batch[flag].default, batch[flag].help)
    assert "--options" not in predict and "--options" not in batch


def test_the_defaults_are_those_of_layout_options() -> None:
    defaults = {f.name: f.default for f in dataclasses.fields(LayoutOptions)}
    for field_name, _, default in LAYOUT_FLAGS.values():
        assert default == defaults[field_name], field_name
    assert layout_options(**{name: default for name, (_, _, default) in LAYOUT_FLAGS.items()}) == LayoutOptions()


def test_each_flag_sets_its_field() -> None:
    # (flag parameter, LayoutOptions field, a value other than the default), written out here
    changes = [
        ("camera_height", "camera_height_m", 1.25),
        ("secondary", "secondary", False),
        ("views", "test_time_views", 2),
        ("plan_source", "plan_source", "floor"),
        ("include_primary", "include_primary", True),
        ("simplify", "simplify_m", 0.1),
        ("polygon", "polygon", "raw"),
        ("align", "align", "off"),
    ]
    assert {flag for flag, _, _ in changes} == set(LAYOUT_FLAGS)
    options = layout_options(**{flag: value for flag, _, value in changes})
    assert options == LayoutOptions(**{field: value for _, field, value in changes})
    for _, field, value in changes:
        assert getattr(options, field) == value != getattr(LayoutOptions(), field)


def test_the_command_receives_the_built_options_and_a_bad_value_exits_2() -> None:
    seen: list[LayoutOptions] = []

    def command(name: str, *, options: LayoutOptions) -> None:
        seen.append(options)

    tiny = typer.Typer()
    tiny.command()(with_layout_flags(command))
    tiny.command("other")(lambda: None)  # a group, so the command is named
    assert CliRunner().invoke(tiny, ["command", "x", "--camera-height", "1.3", "--no-secondary"]).exit_code == 0
    assert seen == [LayoutOptions(camera_height_m=1.3, secondary=False)]
    bad = CliRunner().invoke(tiny, ["command", "x", "--camera-height", "-1"])
    assert bad.exit_code == 2 and bad.stderr.startswith("error: ") and len(seen) == 1


def test_options_must_be_keyword_only() -> None:
    def command(options: LayoutOptions) -> None:
        del options

    with pytest.raises(TypeError, match="keyword-only"):
        with_layout_flags(command)


def test_batch_reports_a_bad_flag_before_it_reads_inputs(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["batch", str(tmp_path / "absent"), "--out", str(tmp_path / "o"), "--views", "3"])
    assert result.exit_code == 2 and not (tmp_path / "o").exists()
