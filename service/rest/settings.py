"""Configuration of the REST service, from ``SEG2REG_*`` environment variables.

Each field's docstring is its ``description`` (``use_attribute_docstrings``) and its documentation:
``docs/figures.py`` writes the list of variables, defaults and descriptions into
``docs/service.md#settings`` from this model, and ``tests/test_figures.py`` fails when that list
is stale.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Annotated, Literal, Optional

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from seg2reg.service.core.options import DEFAULT_ALIGN, DEFAULT_PLAN_SOURCE, TEST_TIME_VIEWS, AlignMode, PlanSource
from seg2reg.service.runtime.cpus import available_cpus, max_useful_threads
from seg2reg.service.runtime.image_formats import DEFAULT_FORMATS, KNOWN_FORMATS
from seg2reg.service.runtime.image_io import DEFAULT_ASPECT_TOLERANCE, DEFAULT_MAX_BYTES, DEFAULT_MAX_PIXELS

ENV_PREFIX = "SEG2REG_"
FORMAT_ALIASES = {"JPG": "JPEG", "HEIC": "HEIF", "TIF": "TIFF"}
"""Other names of a format a deployment may write in ``SEG2REG_IMAGE_FORMATS`` (the file suffixes)."""
MULTIPART_OVERHEAD_BYTES = 64 * 1024
"""Allowance for multipart boundaries, part headers and the small form fields."""

QUEUE_PER_INFERENCE = 3
"""Default queue places per concurrent inference: 4 clients per core that wait for their answers
are never refused."""
OVERLOAD_QUEUE_PER_INFERENCE = 1
"""Default queue places per concurrent inference while refusals go on (``admission``): an admitted
request then waits at most about one inference time before its own (``bench/bench_service.py``
overload: accepted p99 ≤ 4× the unloaded p50)."""


class ServiceSettings(BaseSettings):
    """Service configuration; every field reads ``SEG2REG_<FIELD>`` from the environment."""

    model_config = SettingsConfigDict(
        env_prefix=ENV_PREFIX, extra="ignore", protected_namespaces=(), frozen=True, use_attribute_docstrings=True
    )

    model_path: Optional[Path] = None
    """the `.onnx` model (default: the bundled model); unusable: the service starts, `/readyz` and `POST /layout`
    answer 503"""
    intra_op_threads: Optional[int] = Field(default=None, ge=1)
    """onnxruntime intra-op threads per inference (default: the usable CPUs ÷ concurrent inferences; at most the
    machine's logical CPUs, `os.cpu_count()`: a start-up error above it)"""
    max_upload_bytes: int = Field(default=DEFAULT_MAX_BYTES, gt=0)
    """largest accepted upload, bytes: 413 `payload_too_large` above it"""
    max_pixels: int = Field(default=DEFAULT_MAX_PIXELS, gt=0)
    """largest accepted image, height × width pixels (read from the header): 413 above it"""
    aspect_tolerance: float = Field(default=DEFAULT_ASPECT_TOLERANCE, ge=0, lt=1)
    """accepted deviation from 2:1, abs(W − 2H) / 2H: 422 `invalid_image` above it (the pixels as stored: EXIF
    orientation is ignored, and a panorama stored 1:2 with an orientation tag that turns it is refused saying so)"""
    image_formats: Annotated[frozenset[str], NoDecode] = DEFAULT_FORMATS
    """accepted image formats, comma-separated (`tiff`, `bmp`, `pnm` may be added; `jpg`, `heic` and `tif` name `jpeg`,
    `heif` and `tiff`): 422 for others"""
    secondary: bool = True
    """default of the `secondary` form field: secondary cameras on (true) or off"""
    test_time_views: int = 1
    """network runs averaged per panorama: 1, 2 or 4 (`LayoutOptions`)"""
    plan_source: PlanSource = DEFAULT_PLAN_SOURCE
    """default of the `plan_source` form field: `ceiling` or `floor`"""
    align: AlignMode = DEFAULT_ALIGN
    """default of the `align` form field: `auto`, `on` or `off` (upright alignment)"""
    max_concurrent: Optional[int] = Field(default=None, ge=1)
    """inferences run at once (default: the CPUs the process may use: affinity mask and cgroup CPU quota; at most the
    machine's logical CPUs: each inference holds a model of its own, in a worker process by default)"""
    max_queue: Optional[int] = Field(default=None, ge=0)
    """admitted requests waiting for an inference (default: 3 per concurrent inference); beyond: 503 `overloaded`"""
    overload_queue: Optional[int] = Field(default=None, ge=0)
    """queue places while refusals go on (default: 1 per concurrent inference)"""
    overload_window_s: float = Field(default=2.0, ge=0, allow_inf_nan=False)
    """how long the queue stays short after a refusal that the full queue had no place for, seconds"""
    queue_timeout_s: float = Field(default=10.0, gt=0, allow_inf_nan=False)
    """longest wait for an inference, seconds: 503 `overloaded` after it"""
    memory_budget_bytes: int = Field(default=256 * 1024 * 1024, gt=0)
    """decoded image bytes of all admitted requests together: 503 `overloaded` beyond"""
    body_timeout_s: float = Field(default=30.0, gt=0, allow_inf_nan=False)
    """longest time to receive a request body, seconds: 408 `request_timeout`"""
    header_timeout_s: float = Field(default=10.0, gt=0, allow_inf_nan=False)
    """longest time to receive a request line and headers after a connection opens or a request's first byte, seconds:
    408, connection closed"""
    keep_alive_s: int = Field(default=5, ge=1)
    """an idle keep-alive connection is closed after this many seconds, without an answer (behind a load balancer:
    longer than its idle timeout)"""
    shutdown_timeout_s: float = Field(default=20.0, gt=0, allow_inf_nan=False)
    """on SIGTERM, the longest wait for the requests in progress, seconds; those left are cut off (keep it, and a
    `preStop` delay, below Kubernetes' `terminationGracePeriodSeconds`)"""
    max_connections: int = Field(default=1000, ge=1)
    """open connections per server process; beyond: 503 `overloaded`, closed at once"""
    api_key: Optional[SecretStr] = None
    """when set, every `POST` needs it in `X-API-Key` (401 `unauthorized` otherwise, checked on the headers, compared
    in constant time); set but empty: a start-up error"""
    cors_origins: list[str] = Field(default_factory=list)
    """JSON list of the origins CORS allows (default: none, CORS off)"""
    ready_after_failures: int = Field(default=3, ge=1)
    """consecutive model failures after which `/readyz` answers 503"""
    ready_probe_s: float = Field(default=2.0, gt=0, allow_inf_nan=False)
    """while not ready after failures, a probe inference every this many seconds; its success makes the service ready
    again"""
    inference: Literal["processes", "threads"] = "processes"
    """`processes`: each inference in a worker process of its own; `threads`: on threads of the server process"""

    @property
    def max_body_bytes(self) -> int:
        """The largest request body: the upload cap and ``MULTIPART_OVERHEAD_BYTES`` for the form around it."""
        return self.max_upload_bytes + MULTIPART_OVERHEAD_BYTES

    @property
    def concurrency(self) -> int:
        """Inferences run at once: ``max_concurrent``, else one per CPU this process may use (the
        affinity mask and the container's CPU quota, ``cpus.available_cpus``)."""
        return self.max_concurrent or available_cpus()

    @property
    def queue_length(self) -> int:
        """Admitted requests that may wait: ``max_queue``, else ``QUEUE_PER_INFERENCE`` × concurrency."""
        return self.max_queue if self.max_queue is not None else QUEUE_PER_INFERENCE * self.concurrency

    @property
    def overload_queue_length(self) -> int:
        """Queue places while refusals go on: ``overload_queue``, else ``OVERLOAD_QUEUE_PER_INFERENCE``
        × concurrency; never more than ``queue_length``."""
        length = (
            self.overload_queue if self.overload_queue is not None else OVERLOAD_QUEUE_PER_INFERENCE * self.concurrency
        )
        return min(length, self.queue_length)

    @property
    def threads_per_inference(self) -> int:
        """onnxruntime intra-op threads of the session: ``intra_op_threads``, else cores ÷ concurrency,
        so that the service's compute threads do not outnumber the cores."""
        return self.intra_op_threads or max(1, available_cpus() // self.concurrency)

    @field_validator("api_key")
    @classmethod
    def _key_not_empty(cls, key: Optional[SecretStr]) -> Optional[SecretStr]:
        if key is not None and not key.get_secret_value().strip():
            raise ValueError("is empty: it would match an empty X-API-Key header; unset it to turn auth off")
        return key

    @field_validator("image_formats", mode="before")
    @classmethod
    def _format_names(cls, formats: object) -> object:
        if isinstance(formats, str):
            formats = [name for name in formats.split(",") if name.strip()]
        if isinstance(formats, (list, tuple, set, frozenset)):
            names = frozenset(FORMAT_ALIASES.get(key, key) for key in (str(name).strip().upper() for name in formats))
            if not names or not names <= KNOWN_FORMATS:
                raise ValueError(f"must be a comma-separated list of {', '.join(sorted(KNOWN_FORMATS)).lower()}")
            return names
        return formats

    @field_validator("intra_op_threads", "max_concurrent")
    @classmethod
    def _at_most_the_machine_s_cpus(cls, count: Optional[int]) -> Optional[int]:
        if count is not None and count > max_useful_threads():
            raise ValueError(f"at most {max_useful_threads()} (this machine's logical CPUs), got {count}")
        return count

    @field_validator("test_time_views")
    @classmethod
    def _known_view_count(cls, views: int) -> int:
        if views not in TEST_TIME_VIEWS:
            raise ValueError(f"must be one of {TEST_TIME_VIEWS}")
        return views


@lru_cache(maxsize=1)
def get_settings() -> ServiceSettings:
    """The process-wide settings, read from the environment once."""
    return ServiceSettings()
