"""Fixtures of the CLI tests (defined in ``oracle_model``)."""

from tests.service.oracle_model import oracle_model_path, panorama_png

__all__ = ["oracle_model_path", "panorama_png"]
