"""The runtime, the data layer and evaluation never need torch: with ``import torch`` made
impossible, prediction, room rendering, augmentation and scoring still work."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import shapely

from tests.service.oracle_model import ORACLE_ROOM, encode_image, random_panorama, write_oracle_model

TORCH_FREE_RUN = textwrap.dedent(
    """
    import json, sys

    class NoTorch:  # an environment without torch: any `import torch` raises ModuleNotFoundError
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] == "torch":
                raise ModuleNotFoundError(f"No module named {name!r}", name=name)

    sys.meta_path.insert(0, NoTorch())
    import seg2reg.service
    import seg2reg.service.rest.app
    import seg2reg.service.runtime.predictor
    import seg2reg.cli.main
    from seg2reg.service import LayoutPredictor
    from seg2reg.data.registry import build_dataset
    from seg2reg.data.augment.random_warp import RandomLayoutWarp, RandomLayoutWarpConfig
    from seg2reg.evaluation import compare, evaluate, visualization

    predictor = LayoutPredictor(sys.argv[1], intra_op_threads=1)
    layout = predictor.predict(sys.argv[2])
    rooms = build_dataset("generator", {"n": 2, "seed": 7}, 64)
    warped = RandomLayoutWarp(RandomLayoutWarpConfig())(rooms[0], __import__("numpy").random.default_rng(0))
    scored = evaluate.evaluate(predictor, rooms)
    leaked = sorted(name for name in sys.modules if name.startswith("seg2reg.model"))
    print(json.dumps({"corners": len(layout.floor_polygon), "area": layout.area_m2, "leaked": leaked,
                      "scored": len(scored), "warped": list(warped.image.shape)}))
    """
)


def test_service_and_cli_import_and_predict_without_torch(tmp_path: Path) -> None:
    model = write_oracle_model(tmp_path / "oracle.onnx")
    image = tmp_path / "pano.png"
    image.write_bytes(encode_image(random_panorama(64)))
    result = subprocess.run(
        [sys.executable, "-c", TORCH_FREE_RUN, str(model), str(image)],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["leaked"] == []
    assert report["scored"] == 2 and report["warped"] == [64, 128, 3]
    assert report["corners"] >= 3
    room_area = shapely.Polygon(ORACLE_ROOM).area  # camera 1.6 m high: canonical units are metres
    assert abs(report["area"] - room_area) < 0.08 * room_area
