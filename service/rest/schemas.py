"""The REST API's own JSON bodies: errors and health (the layout document is ``outputs.document``)."""

from __future__ import annotations

from typing import Literal, Optional

from pydantic import BaseModel

from seg2reg.service.outputs.document import ModelInfo


class ErrorDetail(BaseModel):
    """A machine-readable ``code`` (snake_case) and a human ``message``."""

    code: str
    message: str


class ErrorResponse(BaseModel):
    """Every error of the REST API: ``{"error": {"code", "message"}}``."""

    error: ErrorDetail

    @classmethod
    def of(cls, code: str, message: str) -> "ErrorResponse":
        """Shorthand for ``ErrorResponse(error=ErrorDetail(code=code, message=message))``."""
        return cls(error=ErrorDetail(code=code, message=message))


class HealthResponse(BaseModel):
    """``GET /healthz``: ``ok`` with the loaded model, or ``model_not_ready`` with the reason."""

    status: Literal["ok", "model_not_ready"]
    model: Optional[ModelInfo] = None
    message: Optional[str] = None
