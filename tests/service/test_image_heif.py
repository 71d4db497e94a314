"""HEIC/HEIF panoramas (a phone's format) through the optional ``pillow-heif`` (the ``heic`` extra):
sized from the plugin's header parse, decoded by libheif, and a clear 422 when it is absent."""

from __future__ import annotations

import io
import sys

import numpy as np
import pytest
from fastapi.testclient import TestClient
from PIL import Image

from seg2reg.service.core.errors import InvalidImageError
from seg2reg.service.runtime.image_formats import DEFAULT_FORMATS, probe
from seg2reg.service.runtime.image_io import HEIF_DECODE_BYTES_PER_PIXEL, ImageLimits, decode_cost, read_image

HEIGHT = 128

HEIC_PREFIX = b"\x00\x00\x00\x18ftypheic\x00\x00\x00\x00mif1heic"
"""The ``ftyp`` box an iPhone's HEIC starts with (size 24, major brand ``heic``): all a format check
reads before the plugin would."""


def _source() -> np.ndarray:
    """A (128, 256, 3) smooth panorama: horizontal and vertical ramps and a dark band at the horizon."""
    rows, cols = np.mgrid[0:HEIGHT, 0 : 2 * HEIGHT]
    image = np.stack([cols * 255 / (2 * HEIGHT - 1), rows * 255 / (HEIGHT - 1), np.full(rows.shape, 128.0)], -1)
    image[HEIGHT // 2 - 4 : HEIGHT // 2 + 4] *= 0.25
    return image.astype(np.uint8)


@pytest.fixture(scope="module")
def heic() -> bytes:
    pillow_heif = pytest.importorskip("pillow_heif", reason="HEIF needs the heic extra (pillow-heif)")
    pillow_heif.register_heif_opener()
    stream = io.BytesIO()
    Image.fromarray(_source()).save(stream, format="HEIF", quality=95)
    return stream.getvalue()


def test_heif_is_accepted_by_default() -> None:
    assert "HEIF" in DEFAULT_FORMATS


def test_a_heic_panorama_decodes_to_its_source(heic: bytes) -> None:
    assert heic[4:12] == b"ftypheic"
    decoded = read_image(heic)
    assert decoded.shape == (HEIGHT, 2 * HEIGHT, 3) and decoded.dtype == np.uint8
    assert decoded.flags.c_contiguous and decoded.flags.writeable
    error = np.abs(decoded.astype(int) - _source().astype(int))
    assert error.mean() < 3.0, error.mean()  # lossy HEVC at quality 95 on smooth ramps
    assert np.percentile(error, 99) <= 12


def test_a_heic_is_sized_and_charged_from_its_header(heic: bytes) -> None:
    header = probe(heic)
    assert (header.format, header.width, header.height) == ("HEIF", 2 * HEIGHT, HEIGHT)
    assert decode_cost(header) == HEIF_DECODE_BYTES_PER_PIXEL * 2 * HEIGHT * HEIGHT


def test_a_heic_above_the_pixel_limit_is_refused_before_decoding(heic: bytes) -> None:
    from seg2reg.service.core.errors import ImageTooLargeError

    with pytest.raises(ImageTooLargeError):
        read_image(heic, ImageLimits(max_pixels=2 * HEIGHT * HEIGHT - 1))


@pytest.fixture
def without_pillow_heif(monkeypatch: pytest.MonkeyPatch) -> None:
    """As if ``pillow-heif`` were not installed: its import fails and Pillow has no HEIF opener."""
    monkeypatch.setitem(sys.modules, "pillow_heif", None)
    Image.init()
    for registry in (Image.OPEN, Image.MIME, Image.EXTENSION):
        for key in [key for key, value in registry.items() if "HEIF" in (key, value)]:
            monkeypatch.delitem(registry, key)


@pytest.mark.usefixtures("without_pillow_heif")
def test_without_the_extra_a_heic_is_invalid_naming_the_extra() -> None:
    with pytest.raises(InvalidImageError, match=r"pillow-heif.*seg2reg\[heic\]"):
        read_image(HEIC_PREFIX + bytes(64))


@pytest.mark.usefixtures("without_pillow_heif")
def test_without_the_extra_post_layout_answers_422_invalid_image(client: TestClient) -> None:
    response = client.post("/layout", files={"image": ("IMG_0001.HEIC", HEIC_PREFIX + bytes(64), "image/heic")})
    assert response.status_code == 422, response.text
    error = response.json()["error"]
    assert error["code"] == "invalid_image" and "seg2reg[heic]" in error["message"]


def test_a_heic_not_listed_is_refused_as_a_format_not_accepted() -> None:
    with pytest.raises(InvalidImageError, match="HEIF images are not accepted here"):
        read_image(HEIC_PREFIX + bytes(64), ImageLimits(formats=frozenset({"JPEG", "PNG"})))


def test_a_heic_panorama_gets_a_layout(client: TestClient, heic: bytes) -> None:
    response = client.post("/layout", files={"image": ("IMG_0001.HEIC", heic, "image/heic")})
    assert response.status_code == 200, response.text
    assert len(response.json()["floor_polygon"]) >= 3
