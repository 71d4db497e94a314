"""The tables of ``bench/finetune_kfold.py --report``, from its ``results.json`` (numpy and the
evaluation's reliability measures only, so they are tested without torch)."""

from __future__ import annotations

import numpy as np

from seg2reg.evaluation.reliability import confidence_report

AT_HEIGHT = "parent_at_height"
"""The role of the parent's own weights exported at the recipe's input height, untrained."""

FORGETTING = {"parent": "bundled_forgetting", AT_HEIGHT: "parent_at_height_forgetting"}
"""The ``results.json`` key of each parent role's synthetic and MatterportLayout scores."""

CURVE = (4, 8, 16)


def pooled_samples(results: dict, role: str, name: str) -> list[dict]:
    return [
        s
        for fold in results.values()
        if isinstance(fold, dict) and f"{role}_samples" in fold
        for s in fold[f"{role}_samples"][name]
    ]


def pooled_confidence(samples: list[dict]) -> dict | None:
    """``seg2reg evaluate``'s ``confidence_quality`` of pooled per-panorama samples."""
    return confidence_report(
        [s["secondary"]["confidence"] for s in samples], [s["secondary"]["iou_2d"] for s in samples]
    )


def _cell(value: float | None) -> str:
    return "–" if value is None else f"{value:.3f}"


def _fold_keys(results: dict) -> list[str]:
    return [k for k in sorted(results) if k[4:].isdigit() and results[k].get("runs")]


def _fold_table(results: dict, role: str, label: str) -> list[str]:
    """Per fold: ``role``'s scores (``label`` names it) → the all-panoramas model's, and their means."""
    lines = [
        f"| fold | held-out rooms | test panos | train panos | raw: {label} → tuned | visible: {label} → tuned |",
        "|---|---|---|---|---|---|",
    ]
    means: dict[str, list[float]] = {"pr": [], "fr": [], "pv": [], "fv": []}
    for key in _fold_keys(results):
        fold, run = results[key], results[key]["runs"].get("train-all")
        if run is None or role not in fold:
            continue
        rooms = ", ".join(r.removeprefix("complete_room_") for r in results["folds"][int(key[4:])])
        parent = fold[role]
        lines.append(
            f"| {key[4:]} | {rooms} | {run['raw']['n']} | {run['n_train']} | "
            f"{_cell(parent['raw']['iou_2d'])} → {_cell(run['raw']['iou_2d'])} | "
            f"{_cell(parent['visible']['iou_2d'])} → {_cell(run['visible']['iou_2d'])} |"
        )
        for name, value in (
            ("pr", parent["raw"]),
            ("fr", run["raw"]),
            ("pv", parent["visible"]),
            ("fv", run["visible"]),
        ):
            means[name].append(value["iou_2d"])
    if means["pr"]:
        mean = {k: float(np.mean(v)) for k, v in means.items()}
        lines.append(
            f"| mean of folds | | | | {mean['pr']:.3f} → {mean['fr']:.3f} | {mean['pv']:.3f} → {mean['fv']:.3f} |"
        )
    return lines


def _curve_table(results: dict) -> list[str]:
    lines = ["| fold | " + " | ".join(f"{n} panos" for n in CURVE) + " | all |", "|---|" + "---|" * (len(CURVE) + 1)]
    for key in _fold_keys(results):
        runs = results[key]["runs"]
        cells = [_cell(runs[f"train-{n}"]["raw"]["iou_2d"]) if f"train-{n}" in runs else "–" for n in CURVE]
        everything = _cell(runs.get("train-all", {}).get("raw", {}).get("iou_2d"))
        lines.append(f"| {key[4:]} | " + " | ".join(cells) + f" | {everything} |")
    return lines


def _forgetting_table(results: dict, at_height: str) -> list[str]:
    lines = [
        "| model | synthetic test (40 rooms) | MatterportLayout example | minutes to fine-tune |",
        "|---|---|---|---|",
    ]
    for role, label in (("parent", "bundled"), (AT_HEIGHT, f"bundled at {at_height}")):
        scores = results.get(FORGETTING[role])
        if scores is not None:
            lines.append(f"| {label} | {_cell(scores['synthetic']['iou_2d'])} | {_cell(scores['mp3d']['iou_2d'])} | |")
    for key in _fold_keys(results):
        run = results[key]["runs"].get("train-all")
        if run is not None and "synthetic" in run:
            synthetic, mp3d = run["synthetic"]["iou_2d"], run["mp3d"]["iou_2d"]
            lines.append(f"| fold {key[4:]} | {_cell(synthetic)} | {_cell(mp3d)} | {run['minutes']} |")
    return lines


def _confidence_table(results: dict, at_height: str) -> list[str]:
    """How well each model's confidence ranks its own held-out layouts, pooled over the folds."""
    lines = [
        "| model | layouts | Spearman ρ (confidence, IoU) | AUROC (IoU < 0.7) |",
        "|---|---|---|---|",
    ]
    labels = (("parent", "bundled"), (AT_HEIGHT, f"bundled at {at_height}"), ("finetuned", "fine-tuned"))
    for role, label in labels:
        for name in ("raw", "visible"):
            quality = pooled_confidence(pooled_samples(results, role, name))
            if quality is not None:
                lines.append(
                    f"| {label}, {name} | {quality['n']} | {_cell(quality['spearman'])} | "
                    f"{_cell(quality['auroc_iou_below_0.7'])} |"
                )
    return lines


def report_tables(results: dict) -> str:
    """Markdown: the per-fold table (parent vs fine-tuned, raw and visible) and its means, the same
    against the parent at the fold models' input height when measured, the learning curve, the
    forgetting figures and how well each model's confidence ranks its layouts, from a
    ``results.json``."""
    height = results.get("setup", {}).get("recipe", {}).get("image_height")
    at_height = f"{height}×{2 * height}" if height else ""
    lines = _fold_table(results, "parent", "bundled")
    if any(AT_HEIGHT in results[key] for key in _fold_keys(results)):
        lines += ["", *_fold_table(results, AT_HEIGHT, f"bundled at {at_height}")]
    lines += ["", *_curve_table(results), "", *_forgetting_table(results, at_height)]
    lines += ["", *_confidence_table(results, at_height)]
    return "\n".join(lines)
