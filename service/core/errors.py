"""Typed errors of the seg2reg runtime.

Every error carries a stable machine-readable ``code`` and a human ``message``; what a
front end makes of it is the front end's business: the REST app maps each class to an HTTP
status (``seg2reg.service.rest.app.HTTP_STATUS``), the CLI prints the message on stderr and exits
non-zero, training stops with it. Nothing in seg2reg raises bare exceptions for bad input.

The classes stand in four groups, by what went wrong: the input (image, parameters, accepted
formats, credentials), the model and its runtime, the layout engine's result, and capacity.
"""

from __future__ import annotations


class Seg2RegError(Exception):
    """Base class: ``code`` (snake_case) and ``message``.

    A subclass names its code in its header, ``class XError(Seg2RegError, code="x")``, so
    that no error class can be declared without one.
    """

    code = "seg2reg_error"

    def __init_subclass__(cls, *, code: str, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        cls.code = code

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


class InvalidImageError(Seg2RegError, code="invalid_image"):
    """The input is not a decodable image, or not a 2:1 equirectangular panorama."""


class UninformativeImageError(InvalidImageError, code="uninformative_image"):
    """The image is blank or nearly constant: it shows no walls, so any layout would be made up."""


class ImageTooLargeError(Seg2RegError, code="payload_too_large"):
    """The upload exceeds the byte limit or the image exceeds the pixel limit."""


class InvalidParameterError(Seg2RegError, code="invalid_parameter"):
    """A request parameter is out of range (e.g. a non-positive camera height)."""


class NotAcceptableError(Seg2RegError, code="not_acceptable"):
    """The client accepts none of the output formats (``Accept`` header or ``format`` field)."""


class UnauthorizedError(Seg2RegError, code="unauthorized"):
    """A request without the service's API key."""


class InvalidModelError(Seg2RegError, code="invalid_model"):
    """The ONNX file is missing, unreadable, or lacks/contradicts seg2reg metadata."""


class WorkerCrashedError(InvalidModelError, code="worker_crashed"):
    """The worker process that ran an inference died during it (``seg2reg.service.rest.workers``)."""


class ModelNotReadyError(Seg2RegError, code="model_not_ready"):
    """No model is loaded (the service started without one)."""


class MissingDependencyError(Seg2RegError, code="missing_dependency"):
    """An optional library that the request needs is not installed (the message names the extra)."""


class InvalidDensityError(Seg2RegError, ValueError, code="invalid_density"):
    """A density logit map has the wrong shape, dtype or non-finite values."""


class NoValidLayoutError(Seg2RegError, code="no_valid_layout"):
    """The density map does not describe a room around the camera (no usable polygon)."""


class OverloadedError(Seg2RegError, code="overloaded"):
    """The service is at its concurrency, queue or memory limit: retry after ``retry_after_s`` seconds."""

    def __init__(self, message: str, retry_after_s: int) -> None:
        super().__init__(message)
        self.retry_after_s = retry_after_s
