"""``LayoutPredictor``: panorama → ONNX network outputs → ``Layout``, with onnxruntime.

The model is any ONNX graph honouring ``seg2reg.service.core.model_metadata``: input ``image``, the
outputs of the decoder it declares (``RuntimeDecoder.outputs``: ``logits`` (1, 1, h, 2h) for Seg2Reg,
per-column outputs for the HorizonNet- and LED²-Net-style baselines) and a ``seg2reg`` metadata
entry. The predictor refuses a model without that metadata, or whose graph contradicts it, with
``InvalidModelError``, and turns the outputs into a ``Layout`` with the declared decoder's
post-processing (``seg2reg.service.core.decoders.decode_layout``).

Example::

    predictor = LayoutPredictor()          # the bundled default model; or LayoutPredictor("m.onnx")
    layout = predictor.predict("pano.jpg", LayoutOptions(camera_height_m=1.5))
    layout.floor_polygon, layout.layout_height, layout.timings_ms

Upright alignment (``LayoutOptions.align``, ``seg2reg.service.core.geometry.upright``): unless it is
"off", the tilt is estimated on the decoded image and, when it is to be corrected, the
network-size image is levelled (one ``cv2.remap``) before the network and its test-time views,
so the layout is a level floor plan in the gravity-aligned frame with the input's azimuth origin.
``Layout.alignment`` / ``alignment_applied`` say what was found and done.

A predictor is safe to share between threads: ``onnxruntime.InferenceSession.run`` is.
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path
from types import MappingProxyType
from typing import Optional, Union

import cv2
import numpy as np
from numpy.typing import NDArray

from seg2reg.service.core.allocator import retain_freed_memory
from seg2reg.service.core.decoders import DECODERS, decode_layout
from seg2reg.service.core.decoders.outputs import (
    NetworkOutputs,
    check_outputs,
    mean_outputs,
    view_outputs,
)
from seg2reg.service.core.decoders.seg2reg import OUTPUT_NAME
from seg2reg.service.core.errors import (
    InvalidImageError,
    InvalidModelError,
    InvalidParameterError,
    UninformativeImageError,
)
from seg2reg.service.core.geometry.equirect import mirror_columns, rotate_half_turn
from seg2reg.service.core.geometry.rectify import rectify_panorama
from seg2reg.service.core.geometry.upright import MIN_CONFIDENCE, Alignment, estimate_alignment
from seg2reg.service.core.layout import Layout
from seg2reg.service.core.model_metadata import INPUT_NAME, ModelMetadata
from seg2reg.service.core.options import AlignMode, LayoutOptions, checked_options
from seg2reg.service.runtime.blas import one_blas_thread
from seg2reg.service.runtime.image_formats import DEFAULT_FORMATS
from seg2reg.service.runtime.image_io import (
    DEFAULT_ASPECT_TOLERANCE,
    DEFAULT_MAX_BYTES,
    DEFAULT_MAX_PIXELS,
    ImageLimits,
    ImageSource,
    check_aspect,
    check_min_height,
    read_image,
)
from seg2reg.service.runtime.int8_kernels import fused_int8_overflows
from seg2reg.service.runtime.onnx_runtime import check_graph, open_session

PredictorInput = Union[ImageSource, NDArray[np.uint8]]
"""An image path, encoded image bytes, or a decoded (H, W, 3) uint8 RGB array."""

MIN_CONTRAST = 2.0
"""Smallest standard deviation of the grey levels (0–255) of the network-size image: below it the
panorama is blank or nearly so (a lens cap, an all-black or all-white frame), shows no wall, and
is refused with ``UninformativeImageError`` instead of answered with an invented room. Real
photographs, dark rooms included, are far above it (the darkest demo panorama: 32)."""

BUNDLED_MODEL_PATH = Path(__file__).resolve().parents[1] / "assets" / "seg2reg-default.onnx"
"""The default model shipped inside the package (see MODEL_CARD.md)."""


@dataclasses.dataclass(frozen=True, eq=False)  # it holds arrays: equal only to itself
class DensityPrediction:
    """The network output for one panorama.

    Attributes:
        logits: (h, w) float32 density logits (pre-softplus), w = 2h, in the gravity-aligned
            frame when ``alignment_applied``.
        timings_ms: wall time per stage (``decode``, ``align`` unless ``align="off"``: the
            estimate and the levelling, ``preprocess``, ``network``: every test-time view), ms.
        alignment: the upright-alignment estimate; None with ``align="off"``.
        alignment_applied: the network saw the panorama levelled by ``alignment.rotation``.
    """

    logits: NDArray[np.float32]
    timings_ms: dict[str, float]
    alignment: Optional[Alignment] = None
    alignment_applied: bool = False


@dataclasses.dataclass(frozen=True, eq=False)
class NetworkPrediction:
    """The network outputs for one panorama, whatever the decoder.

    Attributes:
        outputs: ``NetworkOutputs`` (``seg2reg.service.core.decoders.outputs``): each output of the
            decoder without its batch axis, averaged over the test-time views, in the
            gravity-aligned frame when ``alignment_applied``.
        timings_ms, alignment, alignment_applied: as ``DensityPrediction``'s.
    """

    outputs: NetworkOutputs
    timings_ms: dict[str, float]
    alignment: Optional[Alignment] = None
    alignment_applied: bool = False


class LayoutPredictor:
    """Room layout from a panorama with an ONNX Seg2Reg density model.

    Args:
        model_path: the ``.onnx`` file (exported by ``seg2reg export-onnx``); ``None``
            uses the bundled default model (``BUNDLED_MODEL_PATH``).
        intra_op_threads: onnxruntime intra-op threads; ``None`` lets onnxruntime decide
            (one per physical core). The layout engine runs on the calling thread
            (``bench/bench_threads.py``: its NumPy steps are too small to gain from a second one).
        aspect_tolerance: accepted |W − 2H| / 2H of input images.
        max_pixels: largest accepted image file, H·W pixels, checked on its header before decoding
            (what decoding it would allocate); an array is in memory already and is not checked.
        max_bytes: largest accepted encoded image, bytes.
        image_formats: accepted image formats (``image_formats.KNOWN_FORMATS``; default JPEG, PNG, WebP, HEIF).

    Raises:
        InvalidModelError: missing or unreadable file, missing or malformed seg2reg
            metadata, or a graph whose input/output contradicts the metadata.
    """

    def __init__(
        self,
        model_path: Union[str, "os.PathLike[str]", None] = None,
        *,
        intra_op_threads: Optional[int] = None,
        aspect_tolerance: float = DEFAULT_ASPECT_TOLERANCE,
        max_pixels: int = DEFAULT_MAX_PIXELS,
        max_bytes: int = DEFAULT_MAX_BYTES,
        image_formats: frozenset[str] = DEFAULT_FORMATS,
    ) -> None:
        retain_freed_memory()  # decoding, the network and the engine reuse freed heap (``allocator``)
        if model_path is not None and not isinstance(model_path, (str, os.PathLike)):
            raise InvalidParameterError(f"model_path must be a path, got {type(model_path).__name__}")
        self.model_path = BUNDLED_MODEL_PATH if model_path is None else Path(model_path)
        self.limits = ImageLimits(
            max_bytes=max_bytes, max_pixels=max_pixels, aspect_tolerance=aspect_tolerance, formats=image_formats
        )
        self._session = open_session(self.model_path, intra_op_threads)
        source = str(self.model_path)
        self.metadata = ModelMetadata.from_metadata_props(
            self._session.get_modelmeta().custom_metadata_map, source=source
        )
        if fused_int8_overflows(str(self.metadata.training.get("quantization", ""))):
            self._session = open_session(self.model_path, intra_op_threads, fuse_int8=False)
        self._outputs = DECODERS.lookup(self.metadata.decoder).outputs
        check_graph(self._session, self.metadata, self._outputs, source)
        self._output_names = [spec.name for spec in self._outputs]

    @property
    def input_size(self) -> tuple[int, int]:
        """(H, W) of the network input, pixels."""
        return self.metadata.input_height, self.metadata.input_width

    @property
    def decoder(self) -> str:
        """The model's decoder (a name in ``seg2reg.service.core.decoders.DECODERS``)."""
        return self.metadata.decoder

    def predict_logits(self, image: PredictorInput, options: Optional[LayoutOptions] = None) -> DensityPrediction:
        """The density logits of a Seg2Reg model (``predict_outputs`` for any decoder).

        Raises:
            InvalidModelError: the model's decoder has no density map (a baseline).
        """
        if OUTPUT_NAME not in self._output_names:
            raise InvalidModelError(f"{self.model_path}: a {self.decoder} model has no density logits")
        found = self.predict_outputs(image, options)
        return DensityPrediction(found.outputs[OUTPUT_NAME], found.timings_ms, found.alignment, found.alignment_applied)

    def predict_outputs(self, image: PredictorInput, options: Optional[LayoutOptions] = None) -> NetworkPrediction:
        """Decode, resize, normalise and run the network.

        Args:
            image: path, encoded bytes, or (H, W, 3) uint8 RGB array (W ≈ 2H).
            options: only ``align`` and ``test_time_views`` are read. ``align`` (see the module
                docstring) may level the image first. ``test_time_views``: network runs averaged,
                1 the (levelled) image; 2 also its mirror; 4 also both turned by π. Each view's
                logits are mapped back to the original columns before the mean, so the output is
                the same map, at 2 or 4 times the network time.

        Returns:
            The decoder's outputs (a Seg2Reg model: ``logits``, the (h, 2h) float32 map), the
            stage timings and the alignment.

        Raises:
            InvalidImageError, ImageTooLargeError: bad input image.
            InvalidModelError: the network returned an unexpected output.
        """
        options = checked_options(options)
        start = time.perf_counter()
        rgb = self._decode(image)
        decoded = time.perf_counter()
        resized = _resize(rgb, self.input_size)
        _check_contrast(resized)
        checked = aligned = time.perf_counter()
        timings = {"decode": 1e3 * (decoded - start)}
        alignment, applied = None, False
        if options.align != "off":
            with one_blas_thread():  # its small matrix products
                # On the decoded image (it downscales internally), unless that is not exactly 2:1.
                alignment = estimate_alignment(rgb if rgb.shape[1] == 2 * rgb.shape[0] else resized)
                applied = _should_apply(alignment, options.align)
                if applied:  # levelled at the network's size: one remap
                    resized = rectify_panorama(resized, alignment.rotation)
            aligned = time.perf_counter()
            timings["align"] = 1e3 * (aligned - checked)
        tensor = self._preprocess(resized)
        preprocessed = time.perf_counter()
        outputs = self._run_views(resized, tensor, options.test_time_views)
        finished = time.perf_counter()
        timings["preprocess"] = 1e3 * ((checked - decoded) + (preprocessed - aligned))
        timings["network"] = 1e3 * (finished - preprocessed)
        return NetworkPrediction(outputs=outputs, timings_ms=timings, alignment=alignment, alignment_applied=applied)

    def layout_from_outputs(self, outputs: NetworkOutputs, options: Optional[LayoutOptions] = None) -> Layout:
        """The layout of this model's ``outputs`` (``predict_outputs``) by its decoder's post-processing.

        Raises:
            NoValidLayoutError: the outputs describe no room around the camera.
        """
        with one_blas_thread():
            return decode_layout(self.decoder, outputs, options)

    def predict(self, image: PredictorInput, options: Optional[LayoutOptions] = None) -> Layout:
        """Room layout of one panorama.

        Args:
            image: path, encoded bytes, or (H, W, 3) uint8 RGB array (W ≈ 2H).
            options: camera height (sets the scale), secondary cameras, simplification, plan
                source and test-time views (``LayoutOptions``; default: its defaults).

        Returns:
            The ``Layout`` (in the gravity-aligned frame when ``alignment_applied``); its
            ``timings_ms`` (ms) holds ``decode``, ``align`` (unless ``align="off"``),
            ``preprocess`` and ``network``, then the layout engine's stages, then ``total`` for
            the whole call; ``alignment`` the estimate (None with ``align="off"``).

        Raises:
            InvalidImageError, ImageTooLargeError: bad input image.
            NoValidLayoutError: the network's outputs describe no room around the camera.
        """
        start = time.perf_counter()
        options = checked_options(options)
        density = self.predict_outputs(image, options)
        layout = self.layout_from_outputs(density.outputs, options)
        engine_stages = {stage: ms for stage, ms in layout.timings_ms.items() if stage != "total"}
        timings = {**density.timings_ms, **engine_stages, "total": 1e3 * (time.perf_counter() - start)}
        return dataclasses.replace(
            layout,
            timings_ms=MappingProxyType(timings),
            alignment=density.alignment,
            alignment_applied=density.alignment_applied,
        )

    def _run_views(
        self, resized: NDArray[np.uint8], tensor: NDArray[np.generic], test_time_views: int
    ) -> NetworkOutputs:
        """Mean outputs over ``test_time_views`` views of the (h, w, 3) ``resized`` image, whose
        own network input is ``tensor``; each view's column outputs are mapped back first."""
        outputs = self._run_network(tensor)
        if test_time_views == 1:
            return outputs
        views = [mirror_columns, rotate_half_turn, _mirror_and_turn][: test_time_views - 1]
        seen = [outputs]
        for view in views:  # every view is its own inverse
            found = self._run_network(self._preprocess(np.ascontiguousarray(view(resized))))
            seen.append(view_outputs(found, view))
        return mean_outputs(seen)

    def _run_network(self, tensor: NDArray[np.generic]) -> NetworkOutputs:
        raw = self._session.run(self._output_names, {INPUT_NAME: tensor})
        return check_outputs(raw, self._outputs, self.metadata, str(self.model_path))

    def _decode(self, image: PredictorInput) -> NDArray[np.uint8]:
        if isinstance(image, (str, os.PathLike, bytes, bytearray, memoryview)):
            return read_image(image, self.limits, min_height=self.metadata.input_height)
        if not isinstance(image, np.ndarray):
            raise InvalidImageError(
                "image must be a file path, the encoded bytes of a file, or an (H, W, 3) uint8 RGB array, "
                f"got {type(image).__module__}.{type(image).__qualname__}"
            )
        if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
            raise InvalidImageError(f"image array must be (H, W, 3) uint8 RGB, got {image.shape} {image.dtype}")
        check_aspect(image.shape[1], image.shape[0], self.limits.aspect_tolerance, "image array")
        check_min_height(image.shape[0], "image array")
        return image

    def _preprocess(self, rgb: NDArray[np.uint8]) -> NDArray[np.generic]:
        """Lay out the (h, w, 3) network-size image as ``input_format`` says."""
        if self.metadata.input_format == "uint8_rgb_nhwc":
            return np.ascontiguousarray(rgb[None])
        mean = np.asarray(self.metadata.mean, dtype=np.float32)
        scale = np.asarray(1.0 / (255.0 * np.asarray(self.metadata.std)), dtype=np.float32)
        normalised = (rgb.astype(np.float32) * scale) - mean * (255.0 * scale)
        return np.ascontiguousarray(normalised.transpose(2, 0, 1)[None])


def _should_apply(alignment: Alignment, mode: AlignMode) -> bool:
    """Level the panorama? "auto": ``alignment.should_rectify`` (trusted and tilted beyond the
    threshold); "on": whenever the estimate is trusted (``MIN_CONFIDENCE``); "off": never."""
    if mode == "auto":
        return alignment.should_rectify
    return mode == "on" and alignment.confidence >= MIN_CONFIDENCE


def _check_contrast(rgb: NDArray[np.uint8]) -> None:
    grey = cv2.cvtColor(rgb[::4, ::4], cv2.COLOR_RGB2GRAY)  # every 4th pixel: a blank frame is blank there too
    contrast = float(grey.std())
    if contrast < MIN_CONTRAST:
        raise UninformativeImageError(
            f"the panorama is blank or nearly uniform (grey-level standard deviation {contrast:.2f} < {MIN_CONTRAST}): "
            "it shows no walls to reconstruct"
        )


def _mirror_and_turn(panorama: NDArray) -> NDArray:
    """Mirrored and turned by π (its own inverse: the two commute)."""
    return rotate_half_turn(mirror_columns(panorama))


def _resize(rgb: NDArray[np.uint8], size: tuple[int, int]) -> NDArray[np.uint8]:
    """(H, W, 3) → (h, w, 3) = ``size`` with INTER_AREA; unchanged when already that size."""
    height, width = size
    if rgb.shape[:2] == (height, width):
        return rgb
    return cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)
