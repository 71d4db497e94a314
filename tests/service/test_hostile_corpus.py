"""Issue 35, item 6: the committed hostile-image corpus (``tests/assets/make_hostile_images.py``)
against ``POST /layout``, and its worst files decoded under an address-space limit."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from seg2reg.service.rest.app import create_app
from seg2reg.service.rest.settings import ServiceSettings
from tests.assets.make_hostile_images import EXPECTED, MAX_FILE_BYTES, OUT, builders
from tests.service.test_error_table import _table

AS_HEADROOM_BYTES = 256 * 1024 * 1024
"""Address space the decoding process may add to what it holds after its imports. A decode of the
TIFF's 44000×22000 (2.9 GB), the PNG's 30000×15000 (1.35 GB) or the JPEG's 60000×30000 (5.4 GB)
would need far more."""
WORST = ("tiff_duplicate_size_tags.tif", "png_header_30000x15000.png", "jpeg_header_60000x30000.jpg")


def test_the_corpus_is_what_the_script_writes_and_small() -> None:
    files = {path.name: path.stat().st_size for path in OUT.iterdir() if path.is_file()}
    assert set(files) == set(EXPECTED) == set(builders())
    assert max(files.values()) <= MAX_FILE_BYTES


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_each_hostile_image_gets_a_documented_answer(client: TestClient, name: str) -> None:
    data = (OUT / name).read_bytes()
    response = client.post("/layout", files={"image": (name, data, "application/octet-stream")})
    status, code = EXPECTED[name]
    assert response.status_code == status, response.text
    body = response.json()
    if code is None:
        assert len(body["floor_polygon"]) >= 3
        return
    assert set(body) == {"error"} and body["error"]["code"] == code
    assert str(status) in _table()[code]


def test_the_duplicated_tiff_tags_are_read_as_libtiff_does_when_tiff_is_on(oracle_model_path: Path) -> None:
    settings = ServiceSettings(
        model_path=oracle_model_path, inference="threads", intra_op_threads=1, image_formats="jpeg,png,webp,tiff"
    )
    data = (OUT / "tiff_duplicate_size_tags.tif").read_bytes()
    with TestClient(create_app(settings)) as svc:
        response = svc.post("/layout", files={"image": ("t.tif", data, "image/tiff")})
    assert response.status_code == 413 and response.json()["error"]["code"] == "payload_too_large"
    assert "44000×22000" in response.json()["error"]["message"]


def test_the_worst_files_are_refused_within_an_address_space_limit() -> None:
    script = textwrap.dedent(
        f"""
        import json, resource, sys
        from seg2reg.service.core.errors import Seg2RegError
        from seg2reg.service.runtime.image_formats import KNOWN_FORMATS
        from seg2reg.service.runtime.image_io import ImageLimits, read_image
        import numpy as np, cv2
        with open("/proc/self/status") as status:
            vm = next(int(line.split()[1]) * 1024 for line in status if line.startswith("VmSize:"))
        bound = vm + {AS_HEADROOM_BYTES}
        resource.setrlimit(resource.RLIMIT_AS, (bound, bound))
        limits = ImageLimits(formats=KNOWN_FORMATS)
        answers = {{}}
        for path in sys.argv[1:]:
            try:
                read_image(path, limits)
                answers[path] = "decoded"
            except Seg2RegError as exc:
                answers[path] = exc.code
        np.zeros({AS_HEADROOM_BYTES // 2}, dtype=np.uint8)  # the headroom is real: this much still fits
        print(json.dumps(answers))
        """
    )
    paths = [str(OUT / name) for name in WORST]
    done = subprocess.run([sys.executable, "-c", script, *paths], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    answers = json.loads(done.stdout.strip().splitlines()[-1])
    assert answers == dict.fromkeys(paths, "payload_too_large")


def test_the_formats_setting_takes_the_suffix_names_too() -> None:
    settings = ServiceSettings(image_formats="jpg, HEIC,tif,png")
    assert settings.image_formats == frozenset({"JPEG", "HEIF", "TIFF", "PNG"})
    with pytest.raises(ValueError, match="comma-separated list of"):
        ServiceSettings(image_formats="jpeg,gif")
