"""Fixtures shared by the torch tests."""

from __future__ import annotations

from typing import Iterator

import pytest


@pytest.fixture()
def one_torch_thread() -> Iterator[None]:
    """One intra-op thread: on a shared 2-core runner, OpenMP barriers across busy cores cost 3× the time.

    torch is imported here, not at module level, so that collecting this folder without torch
    reaches each module's ``importorskip`` and reports the skip."""
    torch = pytest.importorskip("torch")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
