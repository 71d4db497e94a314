"""Typed errors of the seg2reg runtime.

Every error carries a stable machine-readable ``code`` and a human ``message``; what a
front end makes of it is the front end's business: the REST app maps each class to an HTTP
status (``seg2reg.service.rest.app.HTTP_STATUS``), the CLI prints the message on stderr and exits
non-zero, training stops with it. Nothing in seg2reg raises bare exceptions for bad input.
"""

from __future__ import annotations


class Seg2RegError(Exception):
    """Base class: ``code`` (snake_case) and ``message``."""

    code = "seg2reg_error"

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


class InvalidImageError(Seg2RegError):
    """The input is not a decodable image, or not a 2:1 equirectangular panorama."""

    code = "invalid_image"


class UninformativeImageError(InvalidImageError):
    """The image is blank or nearly constant: it shows no walls, so any layout would be made up."""

    code = "uninformative_image"


class ImageTooLargeError(Seg2RegError):
    """The upload exceeds the byte limit or the image exceeds the pixel limit."""

    code = "payload_too_large"


class InvalidParameterError(Seg2RegError):
    """A request parameter is out of range (e.g. a non-positive camera height)."""

    code = "invalid_parameter"


class InvalidModelError(Seg2RegError):
    """The ONNX file is missing, unreadable, or lacks/contradicts seg2reg metadata."""

    code = "invalid_model"


class ModelNotReadyError(Seg2RegError):
    """No model is loaded (the service started without one)."""

    code = "model_not_ready"


class InvalidDensityError(Seg2RegError, ValueError):
    """A density logit map has the wrong shape, dtype or non-finite values."""

    code = "invalid_density"


class NoValidLayoutError(Seg2RegError):
    """The density map does not describe a room around the camera (no usable polygon)."""

    code = "no_valid_layout"


class UnauthorizedError(Seg2RegError):
    """A request without the service's API key."""

    code = "unauthorized"


class MissingDependencyError(Seg2RegError):
    """An optional library that the request needs is not installed (the message names the extra)."""

    code = "missing_dependency"


class WorkerCrashedError(InvalidModelError):
    """The worker process that ran an inference died during it (``seg2reg.service.rest.workers``)."""

    code = "worker_crashed"


class NotAcceptableError(Seg2RegError):
    """The client accepts none of the output formats (``Accept`` header or ``format`` field)."""

    code = "not_acceptable"


class OverloadedError(Seg2RegError):
    """The service is at its concurrency, queue or memory limit: retry after ``retry_after_s`` seconds."""

    code = "overloaded"

    def __init__(self, message: str, retry_after_s: int) -> None:
        super().__init__(message)
        self.retry_after_s = retry_after_s
