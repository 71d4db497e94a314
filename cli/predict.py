"""``seg2reg predict``: the layout of one or more panoramas, as JSON and as files a person can use.

Inputs: image files and folders (a folder stands for its ``.jpg``, ``.jpeg``, ``.png``,
``.webp``, ``.bmp``, ``.tif`` and ``.tiff`` files, sorted by name; with ``--recursive`` also those
of its subfolders, else a folder whose images are all in subfolders is an error naming them).
With several images, ``--out``, ``--overlay``, ``--plan`` and ``--mesh`` must name an existing
folder (or the ``--out-dir`` folder, which is created): ``--out x.json`` is then an error.

Outputs, each optional (at least one is needed). Each is a file for one image (or, when the
path is an existing folder, ``<stem><suffix>`` inside it) and a folder receiving one
``<stem><suffix>`` per image for several::

    --out PATH       layout JSON, <stem>.json
    --out-dir DIR    layout JSON, always DIR/<stem>.json, also for one image (instead of --out)
    --overlay PATH   boundaries and wall corners on the panorama, PNG at its resolution, <stem>.overlay.png
    --plan PATH      SVG floor plan: wall lengths, area, height, camera, scale bar, <stem>.plan.svg
    --mesh PATH      glTF binary textured with the panorama, <stem>.glb (needs the mesh extra)

The flags and their suffixes come from ``seg2reg.service.outputs.OUTPUT_FORMATS`` (one flag per
format that is not a layout document; the documents are ``--format``'s choices). A file named
for a format must end in its suffix (``.json``, ``.png``, ``.svg``, ``.glb``, any case):
``--overlay y.jpg`` is an error, not a PNG under a JPEG name.

``--format json`` (default) writes ``seg2reg.service.outputs.document.LayoutResponse``, the document
``POST /layout`` returns. ``--format horizonnet`` writes HorizonNet's inference JSON
(``{"z0", "z1", "uv"}``) in its place, plus the ``label_cor`` corner file in a
``label_cor`` folder beside it: ``<folder of the JSON>/label_cor/<JSON stem>.txt``. So
``--out-dir DIR --format horizonnet``, with the panoramas copied into ``DIR/img/``, is a
HorizonNet-format dataset that ``seg2reg evaluate --dataset horizonnet --root DIR`` reads.
The writers live in ``seg2reg.service.outputs``.

Every file is written atomically (temporary file in the same directory, then
``os.replace``) once all of an image's outputs are made; an image that fails gets an
``error: ...`` line on stderr and no file, the others are still processed, and the exit
status is non-zero. A layout with reasons for doubt (``seg2reg.service.core.quality``: e.g. floor and ceiling reads
that disagree, usually a tilted panorama or several rooms, or a panorama whose tilt could not be
checked) is written with one ``warning: ...`` line on stderr per reason, the same as the JSON's
``warnings`` list.

``--align auto`` (default) levels a tilted panorama before the network (``on``: also small tilts;
``off``: no estimate); the layout is then a level floor plan, and the overlay, mesh and HorizonNet
outputs are mapped back onto the panorama as given.
"""

from __future__ import annotations

import inspect
import sys
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Optional, Union

import typer
from rich.markup import escape

from seg2reg.cli.console import EXIT_BAD_INPUT, exit_on_error, fail
from seg2reg.cli.layout_flags import ModelPath, with_layout_flags
from seg2reg.service.core.errors import Seg2RegError
from seg2reg.service.core.files import write_atomically
from seg2reg.service.core.layout import Layout
from seg2reg.service.core.options import LayoutOptions
from seg2reg.service.core.quality import layout_warnings
from seg2reg.service.outputs import OUTPUT_FORMATS, OutputFormat, OutputSource, is_written_picture
from seg2reg.service.outputs.document import ModelInfo
from seg2reg.service.outputs.record import Companion
from seg2reg.service.runtime.image_formats import IMAGE_SUFFIXES
from seg2reg.service.runtime.image_io import read_image
from seg2reg.service.runtime.predictor import LayoutPredictor

DOCUMENTS = {name: output for name, output in OUTPUT_FORMATS.items() if output.document}
"""The layout documents ``--out``/``--out-dir`` write, chosen by ``--format``."""

FILE_OUTPUTS = {name: output for name, output in OUTPUT_FORMATS.items() if not output.document}
"""The other formats, each written by its own flag ``--<name> PATH``."""

DEFAULT_DOCUMENT = "json"
FORMAT_HELP = "; ".join(f"{name}: {output.help}" for name, output in DOCUMENTS.items()) + "."


def _check_format(value: str) -> str:
    """``--format`` callback: refuse names other than ``DOCUMENTS`` as a usage error."""
    if value not in DOCUMENTS:
        raise typer.BadParameter(f"must be one of {', '.join(DOCUMENTS)}, got {value!r}")
    return value


def _file_option_help(output: OutputFormat) -> str:
    needs = f"; needs {escape(_install_hint(output.extra))}" if output.extra else ""
    return f"{output.help} (folder: <stem>{output.suffix}){needs}."


def _install_hint(extra: str) -> str:
    return f'pip install "seg2reg[{extra}]"'


def with_file_options(command: Callable[..., None]) -> Callable[..., None]:
    """``command`` with one ``--<name> PATH`` option per ``FILE_OUTPUTS`` format in its signature,
    after ``--out-dir`` (typer reads the signature; the command takes them as ``**files``)."""
    signature = inspect.signature(command)
    files = [
        inspect.Parameter(
            name,
            inspect.Parameter.POSITIONAL_OR_KEYWORD,
            default=None,
            annotation=Annotated[Optional[Path], typer.Option(f"--{name}", help=_file_option_help(output))],
        )
        for name, output in FILE_OUTPUTS.items()
    ]
    declared = [p for p in signature.parameters.values() if p.kind is not inspect.Parameter.VAR_KEYWORD]
    at = [p.name for p in declared].index("out_dir") + 1
    command.__signature__ = signature.replace(parameters=[*declared[:at], *files, *declared[at:]])  # type: ignore[attr-defined]
    return command


def register(app: typer.Typer) -> None:
    """Add the ``predict`` command to the root app."""
    app.command("predict")(with_file_options(with_layout_flags(predict)))


def predict(
    images: Annotated[
        list[Path], typer.Argument(metavar="IMAGE...", help="Equirectangular panoramas (2:1), or folders of them.")
    ],
    out: Annotated[
        Optional[Path], typer.Option("--out", "-o", help="Layout JSON: a file (one image) or a folder (several).")
    ] = None,
    out_dir: Annotated[
        Optional[Path],
        typer.Option("--out-dir", help="Folder for the layout JSON of every image, <stem>.json (subfolders mirrored)."),
    ] = None,
    output_format: Annotated[
        str, typer.Option("--format", help=FORMAT_HELP, callback=_check_format)
    ] = DEFAULT_DOCUMENT,
    model: ModelPath = None,
    threads: Annotated[Optional[int], typer.Option(min=1, help="onnxruntime intra-op threads.")] = None,
    recursive: Annotated[
        bool,
        typer.Option(
            "--recursive", "-r", help="A folder also stands for the images in its subfolders; outputs mirror them."
        ),
    ] = False,
    *,
    options: LayoutOptions,
    **files: Optional[Path],
) -> None:
    """Write the room layout (floor polygon and height, metres) of each panorama as JSON, overlay, plan or mesh."""
    images, names = _expand_folders(images, recursive)
    document = DOCUMENTS[output_format]
    targets = _all_targets(images, names, out, out_dir, files, document)
    with exit_on_error():
        for name in targets[0]:
            OUTPUT_FORMATS[name].check_support()
        predictor = LayoutPredictor(model, intra_op_threads=threads)
    model_info = ModelInfo.from_metadata(predictor.metadata)
    failures = 0
    for image, image_targets in zip(images, targets):
        written: Optional[Path] = None
        try:
            layout, payloads = _outputs(predictor, image, image_targets, options, model_info)
            for written, payload in payloads.items():
                write_atomically(written, payload)
        except Seg2RegError as exc:
            failures += _report_failure(image, exc.message)
            continue
        except OSError as exc:
            reason = exc.strerror or str(exc)
            failures += _report_failure(image, reason if written is None else f"cannot write {written}: {reason}")
            continue
        typer.echo(
            f"{image} -> {', '.join(map(str, payloads))}: {layout.n_vertices} corners, {layout.area_m2:.2f} m², "
            f"height {layout.layout_height:.2f} m"
            + ("" if layout.confidence is None else f", confidence {layout.confidence:.2f}")
        )
        _print_warnings(image, layout)
    if failures:
        raise typer.Exit(EXIT_BAD_INPUT)


def _outputs(
    predictor: LayoutPredictor,
    image: Path,
    targets: dict[str, Path],
    options: LayoutOptions,
    model_info: ModelInfo,
) -> tuple[Layout, dict[Path, Union[str, bytes]]]:
    """Predict one image and make the content of the file of every format in ``targets`` (and of
    its companion), nothing written yet."""
    formats = [OUTPUT_FORMATS[name] for name in targets]
    needs_pixels = any(output.needs_panorama or output.needs_size for output in formats)
    layout = predictor.predict(image, options)  # from the file, so the JSON is the same whatever else is asked
    pixels = read_image(image, predictor.limits) if needs_pixels else None  # the full resolution
    source = OutputSource(pixels, None, image.name, model_info, options.include_primary)
    payloads: dict[Path, Union[str, bytes]] = {}
    for output in formats:
        payloads[targets[output.name]] = output.render(layout, source)
        if output.companion is not None:
            payloads[companion_path(targets[output.name], output.companion)] = output.companion.write(layout, source)
    return layout, payloads


def companion_path(path: Path, companion: Companion) -> Path:
    """Where ``companion`` of the file ``path`` goes: ``<its folder>/<companion folder>/<its stem><suffix>``."""
    return path.parent / companion.folder / f"{path.stem}{companion.suffix}"


def _expand_folders(images: list[Path], recursive: bool = False) -> tuple[list[Path], list[str]]:
    """Each folder replaced by its image files (sorted; also in subfolders if ``recursive``); files kept as given.
    Returns the images and the name of each one's outputs: its path below the folder it was found in,
    without suffix (``a/hall``: the outputs mirror the subfolders), or the stem of a file given as is.

    Without ``recursive``, a folder with no image of its own but images in subfolders is an error naming
    those subfolders; one with images of its own and more in subfolders gets a ``note:`` line on stderr.
    """
    expanded, names = [], []
    for path in images:
        if not path.is_dir():
            expanded.append(path)
            names.append(path.stem)
            continue
        found = _images_in(path, recursive)
        nested = [] if recursive else _folders_with_images(path)
        if not found and nested:
            raise fail(f"{path}: no images in this folder, but {_listed(nested)} hold some: give --recursive")
        if not found:
            raise fail(f"{path}: no {'/'.join(IMAGE_SUFFIXES)} images in this folder")
        if nested:
            print(f"note: {path}: skipping the images in {_listed(nested)} (give --recursive)", file=sys.stderr)
        expanded.extend(found)
        names.extend(image.relative_to(path).with_suffix("").as_posix() for image in found)
    return expanded, names


def _images_in(folder: Path, recursive: bool) -> list[Path]:
    """The image files of ``folder`` (and of every folder below it if ``recursive``), sorted by path;
    not the overlays an earlier run drew beside them (``is_written_picture``)."""
    children = folder.rglob("*") if recursive else folder.iterdir()
    return sorted(child for child in children if child.is_file() and _is_panorama_name(child.name))


def _is_panorama_name(name: str) -> bool:
    return name.lower().endswith(IMAGE_SUFFIXES) and not is_written_picture(name)


def _folders_with_images(folder: Path) -> list[Path]:
    """The subfolders of ``folder`` that hold an image at any depth, sorted."""
    return sorted(child for child in folder.iterdir() if child.is_dir() and _images_in(child, recursive=True))


def _listed(folders: list[Path]) -> str:
    """``a/, b/ and 3 more``: the first few folders by name."""
    names = [f"{folder.name}/" for folder in folders[:5]]
    more = f" and {len(folders) - 5} more" if len(folders) > 5 else ""
    return ", ".join(names) + more


def _all_targets(
    images: list[Path],
    names: list[str],
    out: Optional[Path],
    out_dir: Optional[Path],
    files: dict[str, Optional[Path]],
    document: OutputFormat,
) -> list[dict[str, Path]]:
    """Per image, the path of each format's file (``document`` for ``--out``/``--out-dir``, a
    ``FILE_OUTPUTS`` format for its ``files`` flag), by format name; exits on a conflict."""
    if out is not None and out_dir is not None:
        raise fail("give --out or --out-dir, not both")
    if out_dir is not None and out_dir.exists() and not out_dir.is_dir():
        raise fail(f"--out-dir {out_dir} is a file, not a folder")
    columns: dict[str, list[Path]] = {}
    if out_dir is not None:
        columns[document.name] = _output_paths(names, out_dir, "--out-dir", document, always_folder=True)
    elif out is not None:
        columns[document.name] = _output_paths(names, out, "--out", document)
    for name, path in files.items():
        if path is not None:
            columns[name] = _output_paths(names, path, f"--{name}", FILE_OUTPUTS[name], created=out_dir)
    if not columns:
        flags = ", ".join(f"--{name}" for name in FILE_OUTPUTS)
        raise fail(f"nothing to write: give --out, --out-dir or one of {flags}")
    if document.name != DEFAULT_DOCUMENT and document.name not in columns:
        raise fail(f"--format {document.name} needs --out or --out-dir")
    written = [path for paths in columns.values() for path in paths]
    if document.companion is not None and document.name in columns:
        written += [companion_path(path, document.companion) for path in columns[document.name]]
    counts = Counter(path.resolve() for path in written)
    inputs = {image.resolve() for image in images}
    clashes = sorted(str(path) for path, count in counts.items() if count > 1 or path in inputs)
    if clashes:
        raise fail(f"several outputs (or an output and an input) would be the same file: {', '.join(clashes)}")
    return [{name: paths[index] for name, paths in columns.items()} for index in range(len(images))]


def _output_paths(
    names: list[str],
    out: Path,
    option: str,
    output: OutputFormat,
    always_folder: bool = False,
    created: Optional[Path] = None,
) -> list[Path]:
    """The path of ``output``'s file of each image, ``out/<name><suffix>`` by its output ``names``
    (``_expand_folders``); raises ``typer.Exit`` on an ambiguous path, or on a file whose suffix is not
    the format's (``OutputFormat.check_path``).

    For several images ``out`` must be an existing folder, or ``created`` (the ``--out-dir`` folder).
    """
    into_created = created is not None and out.resolve() == created.resolve()  # the --out-dir, made soon
    if len(names) == 1 and not always_folder:
        if out.is_dir() or into_created:
            return [out / f"{names[0]}{output.suffix}"]
        with exit_on_error():
            output.check_path(out, option)
        return [out]
    if out.exists() and not out.is_dir():
        raise fail(f"{option} {out} must be a directory when predicting {len(names)} images")
    if not always_folder and not out.is_dir() and not into_created:
        raise fail(
            f"{option} {out} must be an existing directory when predicting {len(names)} images "
            "(create it first, or give --out-dir DIR, which is created)"
        )
    duplicates = sorted({name for name, count in Counter(names).items() if count > 1})
    if duplicates:
        raise fail(f"several images would write the same file in {out}: {', '.join(duplicates)}")
    return [out / f"{name}{output.suffix}" for name in names]


def _print_warnings(image: Path, layout: Layout) -> None:
    """One ``warning: <image>: <message>`` line on stderr per ``layout_warnings`` (the JSON's list)."""
    for warning in layout_warnings(layout):
        print(f"warning: {image}: {warning.message}", file=sys.stderr)


def _report_failure(image: Path, message: str) -> int:
    """Print ``error: <image>: <message>`` on stderr; returns 1 (one more failure)."""
    prefix = f"{image}: "
    print(f"error: {message if message.startswith(prefix) else prefix + message}", file=sys.stderr)
    return 1
