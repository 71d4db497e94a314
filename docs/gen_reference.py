"""The docs site's generated pages, and the links of the pages that include a repository file.

An MkDocs hook (``hooks:`` in ``mkdocs.yml``), so every ``mkdocs build`` regenerates them from the
code itself; they exist only in the build, never in ``docs/`` (tests/test_docs_site.py checks
both):

* ``cli.md``: the typer app's click commands, each with its help and every parameter;
* ``rest.md``: the OpenAPI schema's operations, their form fields and responses, and the error codes;
* ``layout-json.md``: ``LayoutResponse``'s JSON schema;
* ``datasets.md``: the dataset kinds of ``seg2reg.data.registry``;
* ``conventions.md``: ``service/core/geometry/equirect.py``'s docstring and constants.

A page line ``--8<-- "FILE"`` includes a repository file (README.md, MODEL_CARD.md,
ARCHITECTURE.md) with its relative links rewritten for the site: ``docs/x.md`` becomes ``x.md``,
the three root files become their pages, and a link to any other repository file becomes its
path in code (that file is not on the site). Run ``python docs/gen_reference.py DIR`` to write
the generated pages into DIR for a look.
"""

from __future__ import annotations

import json
import re
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
ROOT_PAGES = {"README.md": "index.md", "MODEL_CARD.md": "model-card.md", "ARCHITECTURE.md": "architecture.md"}
"""The repository's root Markdown files and the site pages that include them."""

_LINK = re.compile(r"(!?)\[([^\]]*)\]\(([^)\s]+)((?:\s+\"[^\"]*\")?)\)")
_ATTRIBUTE = re.compile(r'\b(src|href)="([^"]+)"')
_SNIPPET = re.compile(r'^--8<-- "([^"]+)"\s*$', re.MULTILINE)


def _cell(text: Any) -> str:
    """``text`` fit for one Markdown table cell (``|``, ``<`` escaped outside code spans)."""
    parts = " ".join(str(text).split()).split("`")  # a pipe in a code span does not split the row
    escaped = (part.replace("|", "\\|").replace("<", "&lt;").replace(">", "&gt;") for part in parts[::2])
    parts[::2] = list(escaped)
    return "`".join(parts)


def _table(header: tuple[str, ...], rows: list[tuple[Any, ...]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_cell(value) for value in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


# -- cli.md ------------------------------------------------------------------------------------------


def _param_row(param: Any, ctx: Any) -> tuple[str, str]:
    """A parameter's names and type, and its help with its default, as ``--help`` words them."""
    record = param.get_help_record(ctx) or (param.name, "")
    return f"`{record[0]}`", record[1].replace("\\[", "[")


def _command_section(name: str, command: Any, level: int) -> list[str]:
    ctx = command.context_class(command, info_name=name)
    lines = [f"{'#' * level} {name}", "", "```text", command.get_usage(ctx), "```", ""]
    lines += [textwrap.dedent(command.help or "").strip().replace("\\[", "["), ""]
    params = [param for param in command.params if not getattr(param, "hidden", False)]
    if params:
        lines.append(_table(("Parameter", "Help"), [_param_row(param, ctx) for param in params]))
    for sub_name, sub in sorted(getattr(command, "commands", {}).items()):
        lines += _command_section(f"{name} {sub_name}", sub, min(level + 1, 6))
    return lines


def cli_page() -> str:
    """The CLI reference: every command of ``seg2reg.cli.main.app``, in help order."""
    import typer.main

    from seg2reg.cli.main import app

    group = typer.main.get_command(app)
    lines = ["# CLI reference", "", "Generated from the typer app (`seg2reg.cli.main`) at build time.", ""]
    lines += [textwrap.dedent(group.help or "").strip(), ""]
    summary = [(f"[`{n}`](#seg2reg-{n})", c.get_short_help_str(100)) for n, c in group.commands.items()]
    lines.append(_table(("Command", "Summary"), summary))
    for name, command in group.commands.items():
        lines += _command_section(f"seg2reg {name}", command, 2)
    return "\n".join(lines)


# -- rest.md -----------------------------------------------------------------------------------------


def _schema_type(schema: dict[str, Any]) -> str:
    if "enum" in schema:
        return " | ".join(f"`{value}`" for value in schema["enum"])
    if "anyOf" in schema:
        return " or ".join(_schema_type(option) for option in schema["anyOf"])
    if "$ref" in schema:
        return schema["$ref"].rsplit("/", 1)[-1]
    kind = schema.get("type", "any")
    if kind == "array":
        return f"array of {_schema_type(schema.get('items', {}))}"
    return f"{kind} ({schema['format']})" if "format" in schema else kind


def _limits(schema: dict[str, Any]) -> str:
    bounds = [("minimum", "≥"), ("exclusiveMinimum", ">"), ("maximum", "≤"), ("exclusiveMaximum", "<")]
    return ", ".join(f"{sign} {schema[key]}" for key, sign in bounds if key in schema)


def _fields(schema: dict[str, Any]) -> str:
    required = set(schema.get("required", []))
    rows = [
        (f"`{name}`", _schema_type(field), "yes" if name in required else "", _limits(field),
         "" if "default" not in field else f"`{json.dumps(field['default'])}`", field.get("description", ""))
        for name, field in schema.get("properties", {}).items()
    ]  # fmt: skip
    return _table(("Field", "Type", "Required", "Limits", "Default", "Description"), rows)


def _operation(method: str, path: str, operation: dict[str, Any], components: dict[str, Any]) -> list[str]:
    lines = [f"## {method.upper()} {path}", "", f"*{operation.get('summary', '')}*", ""]
    lines += [operation.get("description", "").replace("``", "`"), ""]
    headers = [(f"`{p['name']}`", p["in"], p.get("description", "")) for p in operation.get("parameters", [])]
    if headers:
        lines += ["Parameters:", "", _table(("Name", "In", "Description"), headers)]
    for content_type, body in operation.get("requestBody", {}).get("content", {}).items():
        ref = body.get("schema", {}).get("$ref", "")
        lines += [f"Request body, `{content_type}`:", "", _fields(components.get(ref.rsplit("/", 1)[-1], {}))]
    responses = [
        (status, answer.get("description", ""), ", ".join(f"`{kind}`" for kind in answer.get("content", {})))
        for status, answer in operation.get("responses", {}).items()
    ]
    lines += ["Responses:", "", _table(("Status", "Description", "Content"), responses)]
    return lines


TRAINING_PACKAGE = "seg2reg.model"
"""Errors defined there (e.g. an interrupted training run) are never a REST answer, and whether
they are listed would depend on whether the building process had imported them."""


def _error_rows() -> list[tuple[str, ...]]:
    import seg2reg.cli.main  # noqa: F401  every runtime module, so the table never depends on import order
    from seg2reg.service.core import errors
    from seg2reg.service.rest.app import http_status

    found, pending = [], [errors.Seg2RegError]
    while pending:
        cls = pending.pop(0)
        pending += cls.__subclasses__()
        if cls is not errors.Seg2RegError and not cls.__module__.startswith(TRAINING_PACKAGE):
            doc = (cls.__doc__ or "").strip().splitlines()
            meaning = doc[0].replace("``", "`") if doc else ""
            found.append((f"`{cls.code}`", str(http_status(cls.__new__(cls))), cls.__name__, meaning))
    return sorted(found, key=lambda row: (row[1], row[0]))


def rest_page() -> str:
    """The REST reference: every operation of the app's OpenAPI schema, and the error codes."""
    from seg2reg.service.rest.app import create_app
    from seg2reg.service.rest.settings import ServiceSettings

    schema = create_app(ServiceSettings()).openapi()
    components = schema.get("components", {}).get("schemas", {})
    info = schema["info"]
    intro = (
        f"{info['title']} {info['version']}: generated from the OpenAPI schema (`create_app().openapi()`) at "
        "build time; a running service serves it at `/openapi.json` and renders it at `/docs`."
    )
    lines = ["# REST reference", "", intro, ""]
    for path, operations in schema["paths"].items():
        for method, operation in operations.items():
            lines += _operation(method, path, operation, components)
    codes = (
        'Every error body is `{"error": {"code": ..., "message": ...}}`. The codes of seg2reg\'s errors and '
        "their HTTP status (a request that fails validation is 422 `invalid_request`):"
    )
    lines += ["## Error codes", "", codes, ""]
    lines.append(_table(("Code", "Status", "Class", "Meaning"), _error_rows()))
    return "\n".join(lines)


# -- layout-json.md, datasets.md, conventions.md -------------------------------------------------------


def layout_json_page() -> str:
    """``LayoutResponse``'s JSON schema: a table per model, then the schema itself."""
    from seg2reg.service.outputs.document import LayoutResponse

    schema = LayoutResponse.model_json_schema()
    intro = (
        "The JSON answer of `POST /layout` and `seg2reg predict`: `LayoutResponse`'s JSON schema "
        "(`seg2reg.service.outputs.document`), generated at build time."
    )
    lines = ["# Layout JSON", "", intro, ""]
    for name, model in [("LayoutResponse", schema), *schema.get("$defs", {}).items()]:
        lines += [f"## {name}", "", (model.get("description") or "").replace("``", "`"), "", _fields(model)]
    lines += ["## The schema", "", "```json", json.dumps(schema, indent=2, ensure_ascii=False), "```", ""]
    return "\n".join(lines)


def datasets_page() -> str:
    """The registered dataset kinds (``seg2reg.data.registry``)."""
    from seg2reg.data.registry import dataset_kind, list_datasets

    rows = [
        (f"`{n}`", "yes" if dataset_kind(n).reads_root else "", dataset_kind(n).description) for n in list_datasets()
    ]
    intro = (
        "The dataset kinds that training configs (`data.train`, `data.val`: `{kind, options}`) and "
        "`seg2reg evaluate --dataset` accept, from `seg2reg.data.registry` at build time. A kind that reads a "
        "`root` takes the folder or file as its option `root` (`seg2reg evaluate --root`)."
    )
    return "\n".join(["# Datasets", "", intro, "", _table(("Kind", "Reads `root`", "Description"), rows)])


def _rst_to_markdown(doc: str) -> list[str]:
    """A module docstring's sections (an unindented title over an indented body) as Markdown."""
    raw_lines = doc.splitlines()
    lines, in_code = [], False
    for n, raw in enumerate(raw_lines):
        following = raw_lines[n + 1] if n + 1 < len(raw_lines) else ""
        if in_code and raw.strip() and not raw.startswith(" " * 8):
            lines += ["```", ""]
            in_code = False
        if raw.strip() and not raw.startswith(" ") and following.startswith("    "):
            lines += [f"## {raw.strip()}", ""]
            continue
        if in_code:
            if raw.strip() or lines[-1] != "```text":
                lines.append(raw[8:])
            continue
        text = raw.removeprefix("    ").replace("``", "`")
        if text.rstrip().endswith("::"):
            lines += [text.rstrip()[:-1], "", "```text"]
            in_code = True
            continue
        lines.append(text)
    while in_code and lines[-1] == "":
        lines.pop()
    return lines + (["```"] if in_code else [])


def conventions_page() -> str:
    """The coordinate conventions, from ``seg2reg.service.core.geometry.equirect``."""
    from seg2reg.service.core.geometry import equirect

    constants = ("CONVENTION_VERSION", "CANONICAL_CAMERA_HEIGHT", "TEMPORARY_CEILING_Z")
    doc = (equirect.__doc__ or "").strip().split("\n", 1)
    lines = ["# Conventions", "", doc[0], "", "From `service/core/geometry/equirect.py` at build time.", ""]
    lines += _rst_to_markdown(doc[1] if len(doc) > 1 else "")
    lines += ["", "## Constants", "", _table(("Name", "Value"), [(f"`{c}`", getattr(equirect, c)) for c in constants])]
    return "\n".join(lines)


GENERATED: dict[str, Callable[[], str]] = {
    "cli.md": cli_page,
    "rest.md": rest_page,
    "layout-json.md": layout_json_page,
    "datasets.md": datasets_page,
    "conventions.md": conventions_page,
}
"""The generated pages, by their path in the site's sources."""


# -- included repository files ------------------------------------------------------------------------


def _site_target(target: str) -> str | None:
    """A repository-relative link target as a site page, or None when the file is not on the site."""
    path, _, anchor = target.partition("#")
    path = path.removeprefix("./")
    suffix = f"#{anchor}" if anchor else ""
    if path in ROOT_PAGES:
        return ROOT_PAGES[path] + suffix
    if path.startswith("docs/"):
        return path.removeprefix("docs/") + suffix
    return None


def rewrite_links(markdown: str, prefix: str = "", html_base: str = "") -> str:
    """Links to repository files (Markdown links, HTML ``src``/``href``) made valid from a page at the top of the site.

    ``prefix`` is the way from the page's source to the repository root: ``""`` for a root file's
    text, ``"../"`` for a page in ``docs/`` (whose other relative links stay as they are).
    ``html_base`` goes before an HTML attribute's new target: MkDocs leaves raw HTML as it is, so
    a page served from ``model-card/`` needs ``"../"`` there.
    """

    def replace(match: re.Match[str]) -> str:
        bang, text, target, title = match.groups()
        if re.match(r"^([a-z]+:|#|/)", target) or not target.startswith(prefix):
            return match.group(0)
        site = _site_target(target.removeprefix(prefix))
        if site is not None:
            return f"{bang}[{text}]({site}{title})"
        return text if bang else f"{text} (`{target.removeprefix(prefix)}`)"

    def replace_attribute(match: re.Match[str]) -> str:
        name, target = match.groups()
        relative = not re.match(r"^([a-z]+:|#|/)", target) and target.startswith(prefix)
        site = _site_target(target.removeprefix(prefix)) if relative else None
        return f'{name}="{html_base}{site}"' if site is not None else match.group(0)

    def rewrite(part: str) -> str:
        return _ATTRIBUTE.sub(replace_attribute, _LINK.sub(replace, part))

    parts = re.split(r"(^```.*?^```)", markdown, flags=re.MULTILINE | re.DOTALL)
    return "".join(part if part.startswith("```") else rewrite(part) for part in parts)


def include_files(markdown: str, html_base: str = "") -> str:
    """Each ``--8<-- "FILE"`` line replaced by the repository file, its links rewritten."""
    return _SNIPPET.sub(
        lambda m: rewrite_links((ROOT / m.group(1)).read_text(encoding="utf-8"), "", html_base), markdown
    )


# -- MkDocs hooks -------------------------------------------------------------------------------------


def on_files(files: Any, config: Any) -> Any:
    """Add the generated pages to the build (they are never written into ``docs/``)."""
    from mkdocs.structure.files import File

    for src_uri, make in GENERATED.items():
        files.append(File.generated(config, src_uri, content=make()))
    return files


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    """Include the repository files a page names; links out of ``docs/`` point into the site."""
    html_base = "../" * page.url.count("/")  # "model-card/" → "../"; the home page "" → ""
    return rewrite_links(include_files(markdown, html_base), "../")


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python docs/gen_reference.py DIR", file=sys.stderr)
        return 2
    out = Path(argv[0])
    out.mkdir(parents=True, exist_ok=True)
    for src_uri, make in GENERATED.items():
        (out / src_uri).write_text(make(), encoding="utf-8")
        print(out / src_uri)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
