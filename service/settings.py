"""Configuration of the REST service, from ``SEG2REG_*`` environment variables.

=============================  =========================================================
``SEG2REG_MODEL_PATH``         the ``.onnx`` model (default: the bundled model); unusable →
                               the service starts and answers 503 ``model_not_ready``
``SEG2REG_INTRA_OP_THREADS``   onnxruntime intra-op threads (default: onnxruntime's choice)
``SEG2REG_MAX_UPLOAD_BYTES``   largest accepted upload, bytes → 413 above it
``SEG2REG_MAX_PIXELS``         largest accepted image H·W → 413 above it
``SEG2REG_ASPECT_TOLERANCE``   accepted |W − 2H| / 2H → 422 above it
``SEG2REG_SECONDARY``          default of the ``secondary`` form field (true/false)
``SEG2REG_TEST_TIME_VIEWS``    network runs averaged per panorama: 1, 2 or 4 (``LayoutOptions``)
``SEG2REG_PLAN_SOURCE``        default of the ``plan_source`` form field: ceiling or floor
=============================  =========================================================
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Optional

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from seg2reg.service.image_io import DEFAULT_ASPECT_TOLERANCE, DEFAULT_MAX_BYTES, DEFAULT_MAX_PIXELS
from seg2reg.service.options import DEFAULT_PLAN_SOURCE, TEST_TIME_VIEWS, LayoutOptions, PlanSource

ENV_PREFIX = "SEG2REG_"


class ServiceSettings(BaseSettings):
    """Service configuration; every field reads ``SEG2REG_<FIELD>`` from the environment."""

    model_config = SettingsConfigDict(env_prefix=ENV_PREFIX, extra="ignore", protected_namespaces=(), frozen=True)

    model_path: Optional[Path] = None
    intra_op_threads: Optional[int] = Field(default=None, ge=1)
    max_upload_bytes: int = Field(default=DEFAULT_MAX_BYTES, gt=0)
    max_pixels: int = Field(default=DEFAULT_MAX_PIXELS, gt=0)
    aspect_tolerance: float = Field(default=DEFAULT_ASPECT_TOLERANCE, ge=0, lt=1)
    secondary: bool = True
    test_time_views: int = 1
    plan_source: PlanSource = DEFAULT_PLAN_SOURCE

    def layout_options(self) -> LayoutOptions:
        """The ``LayoutOptions`` every request starts from (its form fields override them)."""
        return LayoutOptions(
            secondary=self.secondary, plan_source=self.plan_source, test_time_views=self.test_time_views
        )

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
