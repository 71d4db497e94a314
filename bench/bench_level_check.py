"""Benchmark of the upright check on level panoramas: ``level_check`` against the full estimate.

Every already-level real panorama of ``../shared/data/demo_panos`` (the DuLa-Net figures, the
authors' aligned HorizonNet and LayoutNet demos, PanoContext), resized to ``--size``×2·``--size``,
is timed with ``level_check`` (what ``estimate_alignment`` runs first) and with
``estimate_alignment(quick=False)`` (the full estimate, what every image paid before), alternating
within each run so that both see the same load: median wall time over ``--runs`` runs after a
warm-up, one OpenCV and one BLAS thread (the batch workers' and the service's setting). It also
prints whether the check accepted each image and the tilt each method found.

    python bench/bench_level_check.py [--runs 15] [--size 512]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_service import cpu_description  # noqa: E402

from seg2reg.service.core.geometry.upright import estimate_alignment, level_check  # noqa: E402
from seg2reg.service.runtime.blas import limit_blas_threads  # noqa: E402

DEMO = Path(os.environ.get("SEG2REG_DATA", "../shared/data")) / "demo_panos" / "no_gt"
LEVEL_PANORAMAS = (
    "dulanet_fig_001.jpg",
    "dulanet_fig_002.jpg",
    "dulanet_fig_003.jpg",
    "dulanet_fig_004.jpg",
    "horizonnet_demo_aligned.png",
    "layoutnet_demo_aligned.png",
    "panocontext_pano_asmasuxybohhcj.png",
)


def _timed(function, image: np.ndarray) -> tuple[float, object]:
    start = time.perf_counter()
    found = function(image)
    return 1e3 * (time.perf_counter() - start), found


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=15)
    parser.add_argument("--size", type=int, default=512, help="rows (columns: twice)")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    limit_blas_threads()
    print(cpu_description())
    print(f"{'panorama':40s} {'check ms':>9s} {'full ms':>8s} {'accepted':>9s} {'tilt check':>10s} {'tilt full':>9s}")
    checks, fulls = [], []
    for name in LEVEL_PANORAMAS:
        path = DEMO / name
        if not path.is_file():
            print(f"{name}: not available, skipped")
            continue
        image = cv2.resize(cv2.imread(str(path))[..., ::-1], (2 * args.size, args.size), interpolation=cv2.INTER_AREA)
        full = estimate_alignment(image, quick=False)
        quick = level_check(image)  # warm-up of both
        times: dict[str, list[float]] = {"check": [], "full": []}
        for _ in range(args.runs):
            times["check"].append(_timed(level_check, image)[0])
            times["full"].append(_timed(lambda im: estimate_alignment(im, quick=False), image)[0])
        check_ms, full_ms = float(np.median(times["check"])), float(np.median(times["full"]))
        checks.append(check_ms)
        fulls.append(full_ms)
        tilt = "-" if quick is None else f"{quick.tilt_deg:.2f}°"
        print(
            f"{name:40s} {check_ms:9.1f} {full_ms:8.1f} {str(quick is not None):>9s} {tilt:>10s} {full.tilt_deg:8.2f}°"
        )
    if checks:
        print(f"median over panoramas: check {np.median(checks):.1f} ms, full estimate {np.median(fulls):.1f} ms")


if __name__ == "__main__":
    main()
