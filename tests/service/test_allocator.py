"""Freed heap memory kept for reuse: the layout engine stops faulting its arrays in anew."""

from __future__ import annotations

import json
import platform
import subprocess
import sys

import pytest

from seg2reg.service.core.allocator import retain_freed_memory

GLIBC = platform.system() == "Linux" and platform.libc_ver()[0] == "glibc"

# A fresh process (its allocation history is what decides glibc's thresholds) that makes layouts of
# exact 256×512 maps and counts the minor page faults of the last ones: with the thresholds at
# glibc's starting 128 KiB held there (the state an unlucky history leaves, without the dynamic
# raise that a lucky one brings), or fixed by ``retain_freed_memory``.
_PROBE = """
import ctypes, json, resource, sys
import numpy as np
from seg2reg.service.core import allocator, layout
from seg2reg.service.core.geometry.layout_maps import density_logits_from_layout
if sys.argv[1] == "retain":
    assert allocator.retain_freed_memory()
else:
    layout.retain_freed_memory = lambda: False
    mallopt = ctypes.CDLL(None).mallopt
    assert mallopt(allocator._M_MMAP_THRESHOLD, 128 * 1024) == 1
    assert mallopt(allocator._M_TRIM_THRESHOLD, 128 * 1024) == 1
room = np.array([[-2.0, -1.5], [4.0, -1.5], [4.0, 3.0], [1.0, 3.0], [1.0, 5.0], [-2.0, 5.0]])
logits = density_logits_from_layout(room, 2.8, 256, 512)
for _ in range(2):
    layout.density_to_layout(logits)
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(3):
    layout.density_to_layout(logits)
print(json.dumps((resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 3))
"""


def _faults_per_layout(mode: str) -> float:
    result = subprocess.run([sys.executable, "-c", _PROBE, mode], capture_output=True, text=True, check=True)
    return float(json.loads(result.stdout.strip().splitlines()[-1]))


@pytest.mark.skipif(not GLIBC, reason="the thresholds are glibc's")
def test_retained_memory_stops_the_page_faults_of_the_engines_arrays() -> None:
    assert retain_freed_memory()
    # At 128 KiB the engine faults its arrays in anew (about 10 MB a 256×512 layout, 4 KiB a
    # fault); with the thresholds fixed, kept heap serves them.
    low, retained = _faults_per_layout("low"), _faults_per_layout("retain")
    assert low > 500
    assert retained < 200


@pytest.mark.skipif(GLIBC, reason="only off glibc")
def test_retaining_memory_is_a_no_op_off_glibc() -> None:
    assert retain_freed_memory() is False
