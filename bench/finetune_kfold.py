"""Grouped K-fold measurement of ``seg2reg finetune`` on the ZInD sample (issue: adapt to your rooms).

The ZInD sample is one home and the project's test set, so fold models are scored and deleted,
never kept. Folds group panoramas by ZInD *complete room* (floor → complete room → partial room
→ panorama): no panorama of a test room, or of a partial room merged with it, is in that fold's
training set. Only panoramas inside their room are used (26 of 32), as in every ZInD score here.

For each fold this script:

1. writes the fold's training rooms as a labelled folder (``seg2reg.data.labelled``: one
   subfolder per complete room, the image linked, seg2reg layout JSON of its raw layout), and
   the held-out rooms twice, with raw and with visible layouts;
2. fine-tunes the parent model on 4, 8, 16 and all training panoramas (``adapt``, the code
   behind ``seg2reg finetune``), with the recipe given on the command line;
3. scores the parent and each fold model on the held-out raw and visible layouts, and the
   all-panoramas model also on the synthetic test rooms and the MatterportLayout example
   (forgetting), with ``seg2reg.evaluation.evaluate`` (what ``seg2reg evaluate`` runs). When the
   recipe's ``--image-height`` is not the parent's, the parent's own weights exported at that
   height, untrained, are scored on the same sets: what the resolution alone costs.

Results go to ``--out/results.json`` as they come (a rerun skips the runs already there), and
the pooled per-panorama reports to ``--out/pooled-{parent,parent_at_height,finetuned}-{raw,visible}.json``
for ``seg2reg compare``.

    python bench/finetune_kfold.py --out /tmp/kfold-256 --steps 300 [--image-height 128] [--no-curve]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from seg2reg.data.labelled import load_labelled_dir
from seg2reg.data.registry import build_dataset
from seg2reg.data.zind import ZindFilter, zind_records
from seg2reg.evaluation.evaluate import evaluate, summarise
from seg2reg.evaluation.visualization import write_visualisation
from seg2reg.model.export import export_onnx
from seg2reg.model.onnx_restore import restore_network
from seg2reg.model.training.adapt import AdaptRecipe, adapt
from seg2reg.service.runtime.predictor import BUNDLED_MODEL_PATH, LayoutPredictor

sys.path.insert(1, str(Path(__file__).resolve().parent))  # for kfold_report
from kfold_report import AT_HEIGHT, CURVE, FORGETTING, pooled_confidence, pooled_samples, report_tables  # noqa: E402

DATA = Path(os.environ.get("SEG2REG_DATA", "../shared/data"))
SYNTH_TEST_SEED = 5_000_000


def cpu_description() -> str:
    """The CPU model and its SIMD flags of interest."""
    info = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").exists() else ""
    model = next((line.split(":", 1)[1].strip() for line in info.splitlines() if line.startswith("model name")), "")
    flags = next((line.split(":", 1)[1].split() for line in info.splitlines() if line.startswith("flags")), [])
    simd = [f for f in flags if f.startswith(("avx", "amx", "fma"))]
    return f"{model or platform.processor()} ({os.cpu_count()} cores; {' '.join(simd)})"


def zind_rooms(root: Path) -> dict[str, list]:
    """{complete room: [(raw record, visible record), ...]} of the panoramas inside their room."""
    raw = zind_records(root, ZindFilter("raw", primary_only=False, inside_only=True))
    visible = {r.name: r for r in zind_records(root, ZindFilter("visible", primary_only=False, inside_only=True))}
    rooms: dict[str, list] = {}
    for record in raw:
        rooms.setdefault(record.extra["complete_room"], []).append((record, visible.get(record.name)))
    return rooms


def grouped_folds(rooms: dict[str, list], k: int) -> list[list[str]]:
    """Complete rooms in ``k`` folds, largest room first into the fold with fewest panoramas."""
    folds: list[list[str]] = [[] for _ in range(k)]
    sizes = [0] * k
    for room in sorted(rooms, key=lambda r: (-len(rooms[r]), r)):
        target = int(np.argmin(sizes))
        folds[target].append(room)
        sizes[target] += len(rooms[room])
    return folds


def write_label(record, folder: Path) -> None:
    """Link the panorama into ``folder/<complete room>/`` with a seg2reg layout JSON of ``record``."""
    room = folder / record.extra["complete_room"]
    room.mkdir(parents=True, exist_ok=True)
    stem = record.extra["pano"]
    image = room / f"{stem}{record.image_path.suffix}"
    if not image.exists():
        image.symlink_to(record.image_path.resolve())
    document = {
        "schema_version": "1",
        "units": "m",
        "floor_polygon": record.floor_polygon.tolist(),
        "layout_height": float(record.layout_height),
        "camera_height": 1.6,
        "source": "zind",
    }
    (room / f"{stem}.json").write_text(json.dumps(document))


def fold_folders(rooms: dict[str, list], test_rooms: list[str], work: Path, seed: int) -> dict[str, Path]:
    """The fold's labelled folders: ``test-raw``, ``test-visible``, ``train-all`` and ``train-<n>``."""
    shutil.rmtree(work, ignore_errors=True)
    train = [pair[0] for room, pairs in sorted(rooms.items()) if room not in test_rooms for pair in pairs]
    folders = {"test-raw": work / "test-raw", "test-visible": work / "test-visible", "train-all": work / "train-all"}
    for room in test_rooms:
        for raw, visible in rooms[room]:
            write_label(raw, folders["test-raw"])
            if visible is not None:
                write_label(visible, folders["test-visible"])
    for record in train:
        write_label(record, folders["train-all"])
    order = np.random.default_rng(seed).permutation(len(train))
    for n in CURVE:
        if n < len(train):
            folders[f"train-{n}"] = work / f"train-{n}"
            for index in order[:n]:
                write_label(train[index], folders[f"train-{n}"])
    return folders


def score(model: Path, samples, viz: Path | None = None) -> dict:
    """``seg2reg evaluate``'s report of ``model`` on ``samples``; with ``viz``, its pictures there
    (what ``seg2reg evaluate --viz`` writes)."""

    def picture(sample, result) -> None:
        if viz is not None:
            write_visualisation(viz, sample, result.layouts)

    return summarise(evaluate(LayoutPredictor(model), samples, on_sample=picture), {"model": str(model)})


def parent_at_height(height: int | None, work: Path) -> Path | None:
    """The parent's weights exported at the fold models' input height, untrained (what the
    resolution alone does), or None at the parent's own height."""
    if height is None or height == LayoutPredictor(BUNDLED_MODEL_PATH).metadata.input_height:
        return None
    path = work / f"parent-{height}x{2 * height}.onnx"
    if not path.exists():
        network, _ = restore_network(BUNDLED_MODEL_PATH)
        export_onnx(network, path, height=height, name=f"bundled-at-{height}x{2 * height}")
    return path


def brief(report: dict) -> dict:
    return {key: report[key] for key in ("n", "iou_2d", "iou_3d", "height_abs_error")}


def forgetting_sets(work: Path) -> dict:
    """The synthetic test rooms (``seg2reg synth --seed 5000000``) and the MatterportLayout example."""
    synth = work / "synth-test"
    if not synth.exists():
        subprocess.run(
            [
                sys.executable,
                "-m",
                "seg2reg.cli",
                "synth",
                "--out",
                str(synth),
                "--n",
                "40",
                "--seed",
                str(SYNTH_TEST_SEED),
                "--size",
                "512x1024",
            ],
            check=True,
        )
    mp3d = DATA / "demo_panos/with_gt/mp3d_1LXtFkjw3qL_4b77e304d83943999198c3cd4457512c.json"
    return {
        "synthetic": build_dataset("synthetic", {"root": str(synth)}),
        "mp3d": build_dataset("mp3d-json", {"root": str(mp3d)}),
    }


def run_fold(
    fold: int,
    folders: dict[str, Path],
    recipe: AdaptRecipe,
    work: Path,
    results: dict,
    extra_sets: dict,
    parents: dict[str, Path],
    viz: bool = False,
) -> None:
    """Score the ``parents`` (role → model) and fine-tune and score each training size of one
    fold; with ``viz``, the held-out raw rooms' pictures of the parent and the all-panoramas model
    go to ``work/viz-{parent,finetuned}``."""
    tests = {name: load_labelled_dir(folders[f"test-{name}"]) for name in ("raw", "visible")}
    key = f"fold{fold}"
    entry = results.setdefault(key, {"runs": {}})
    if viz:
        score(BUNDLED_MODEL_PATH, tests["raw"], work / "viz-parent")
    for role, model in parents.items():
        if role not in entry:
            reports = {name: score(model, samples) for name, samples in tests.items()}
            entry[role] = {name: brief(r) for name, r in reports.items()}
            entry[f"{role}_samples"] = {name: r["samples"] for name, r in reports.items()}
    for size in [name for name in folders if name.startswith("train-")]:
        if size in entry["runs"]:
            continue
        run_dir = work / f"run-{size}"
        shutil.rmtree(run_dir, ignore_errors=True)
        start = time.perf_counter()
        result = adapt(folders[size], run_dir, recipe, show_progress=False)
        minutes = (time.perf_counter() - start) / 60
        reports = {name: score(result.model_path, samples) for name, samples in tests.items()}
        if viz and size == "train-all":
            score(result.model_path, tests["raw"], work / "viz-finetuned")
        run = {"n_train": result.n_train, "minutes": round(minutes, 2), **{n: brief(r) for n, r in reports.items()}}
        if size == "train-all":
            run.update({name: brief(score(result.model_path, s)) for name, s in extra_sets.items()})
            entry["finetuned_samples"] = {name: r["samples"] for name, r in reports.items()}
        entry["runs"][size] = run
        shutil.rmtree(run_dir, ignore_errors=True)  # fold models are scored and discarded
        print(json.dumps({key: {size: run}}), flush=True)
        yield_results(results, work)


def yield_results(results: dict, work: Path) -> None:
    path = work / "results.json"
    path.write_text(json.dumps(results, indent=1))


def pooled_reports(results: dict, work: Path) -> None:
    """Per-panorama reports of the parents and fine-tuned models over all folds, for ``seg2reg compare``."""
    for role in ("parent", AT_HEIGHT, "finetuned"):
        for name in ("raw", "visible"):
            samples = pooled_samples(results, role, name)
            if samples:
                ious = [s["secondary"]["iou_2d"] for s in samples]
                report = {
                    "dataset": f"zind-kfold-{name}",
                    "model": role,
                    "n": len(samples),
                    "iou_2d": float(np.mean(ious)),
                    "confidence_quality": pooled_confidence(samples),
                    "samples": samples,
                }
                (work / f"pooled-{role}-{name}.json").write_text(json.dumps(report))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="work folder (outside the repository)")
    parser.add_argument("--k", type=int, default=4)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--image-height", type=int, default=None)
    parser.add_argument("--lr", type=float, default=2e-4)
    parser.add_argument("--backbone-lr-scale", type=float, default=0.5)
    parser.add_argument("--frozen-stages", type=int, default=0)
    parser.add_argument("--synthetic-fraction", type=float, default=0.25)
    parser.add_argument("--folds", type=int, nargs="*", default=None, help="only these folds")
    parser.add_argument("--no-curve", action="store_true", help="only the all-panoramas runs")
    parser.add_argument("--report", action="store_true", help="print the tables of --out/results.json and stop")
    parser.add_argument(
        "--viz", action="store_true", help="pictures of the held-out raw rooms, parent and fold model, in --out/fold*/"
    )
    args = parser.parse_args()
    if args.report:
        print(report_tables(json.loads((args.out / "results.json").read_text())))
        return
    recipe = AdaptRecipe(
        steps=args.steps,
        lr=args.lr,
        backbone_lr_scale=args.backbone_lr_scale,
        frozen_stages=args.frozen_stages,
        synthetic_fraction=args.synthetic_fraction,
        image_height=args.image_height,
    )
    args.out.mkdir(parents=True, exist_ok=True)
    results_path = args.out / "results.json"
    results = json.loads(results_path.read_text()) if results_path.exists() else {}
    results["setup"] = {"cpu": cpu_description(), "recipe": vars(args) | {"out": str(args.out)}}
    rooms = zind_rooms(DATA / "zind_sample")
    folds = grouped_folds(rooms, args.k)
    results["folds"] = folds
    extra_sets = forgetting_sets(args.out)
    at_height = parent_at_height(args.image_height, args.out)
    parents = {"parent": BUNDLED_MODEL_PATH, **({AT_HEIGHT: at_height} if at_height else {})}
    for role, model in parents.items():
        if FORGETTING[role] not in results:
            results[FORGETTING[role]] = {name: brief(score(model, s)) for name, s in extra_sets.items()}
    for fold, test_rooms in enumerate(folds):
        if args.folds is not None and fold not in args.folds:
            continue
        folders = fold_folders(rooms, test_rooms, args.out / f"fold{fold}", seed=fold)
        if args.no_curve:
            folders = {k: v for k, v in folders.items() if not k.startswith("train-") or k == "train-all"}
        run_fold(fold, folders, recipe, args.out / f"fold{fold}", results, extra_sets, parents, args.viz)
        yield_results(results, args.out)
    pooled_reports(results, args.out)
    yield_results(results, args.out)


if __name__ == "__main__":
    main()
