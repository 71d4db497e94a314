"""How many CPUs this process may really use: the affinity mask and the container's CPU quota.

``os.cpu_count()`` counts the host's cores: in ``docker run --cpus 2`` on a 64-core host it says 64,
and a service sized by it starts 64 inference workers (about 120 MiB each) to share two cores.
``available_cpus`` takes the smallest of

* the affinity mask (``os.sched_getaffinity``: ``taskset``, ``docker --cpuset-cpus``), and
* the CPU quota of the process's cgroup and of every cgroup above it, rounded up to whole CPUs:
  cgroup v2 ``cpu.max`` (``"<quota> <period>"``, or ``"max <period>"`` for none) and cgroup v1
  ``cpu.cfs_quota_us`` ÷ ``cpu.cfs_period_us`` (a quota of -1 for none).

The cgroup of the process comes from ``/proc/self/cgroup`` (``0::/path`` for v2,
``N:cpu,cpuacct:/path`` for v1); inside a container's cgroup namespace the path is usually ``/``,
so the files at the mount point are the container's own. Missing or unreadable files mean no quota.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Optional

CGROUP_ROOT = Path("/sys/fs/cgroup")
SELF_CGROUP = Path("/proc/self/cgroup")


def available_cpus(cgroup_root: Path = CGROUP_ROOT, self_cgroup: Path = SELF_CGROUP) -> int:
    """CPUs this process may use: min(affinity mask, cgroup quota rounded up), at least 1."""
    if hasattr(os, "sched_getaffinity"):
        cpus = len(os.sched_getaffinity(0))
    else:  # pragma: no cover - macOS and Windows have no affinity call
        cpus = os.cpu_count() or 1
    quota = cgroup_cpu_quota(cgroup_root, self_cgroup)
    if quota is not None:
        cpus = min(cpus, math.ceil(quota))
    return max(1, cpus)


def max_useful_threads() -> int:
    """The most threads one computation can run at once: the machine's logical CPUs
    (``os.cpu_count()``). More only queue; thousands take minutes just to start (onnxruntime's
    pool of 10,000 threads took 4 min 20 s for one panorama on 2 cores)."""
    return os.cpu_count() or 1


def cgroup_cpu_quota(cgroup_root: Path = CGROUP_ROOT, self_cgroup: Path = SELF_CGROUP) -> Optional[float]:
    """The smallest CPU quota (in CPUs) of the process's cgroups, v2 and v1; None when there is none."""
    quotas = [quota for folder in _v2_folders(cgroup_root, self_cgroup) if (quota := _v2_quota(folder)) is not None]
    quotas += [quota for folder in _v1_folders(cgroup_root, self_cgroup) if (quota := _v1_quota(folder)) is not None]
    return min(quotas) if quotas else None


def _memberships(self_cgroup: Path) -> list[tuple[str, str]]:
    """(controllers, path) of each line of ``/proc/self/cgroup``."""
    try:
        lines = self_cgroup.read_text().splitlines()
    except OSError:
        return []
    found = []
    for line in lines:
        parts = line.split(":", 2)
        if len(parts) == 3:
            found.append((parts[1], parts[2]))
    return found


def _with_ancestors(mount: Path, path: str) -> list[Path]:
    """``mount/path`` and each folder above it up to ``mount``, deepest first (existing ones only)."""
    folder = mount / path.strip("/")
    chain = [folder, *folder.parents]
    return [f for f in chain if f.is_relative_to(mount) and f.is_dir()]


def _v2_folders(root: Path, self_cgroup: Path) -> list[Path]:
    folders: list[Path] = []
    for controllers, path in _memberships(self_cgroup):
        if controllers == "":
            for mount in (root, root / "unified"):
                folders += _with_ancestors(mount, path)
    return folders


def _v1_folders(root: Path, self_cgroup: Path) -> list[Path]:
    folders: list[Path] = []
    for controllers, path in _memberships(self_cgroup):
        names = controllers.split(",")
        if "cpu" in names:
            for mount in (root / "cpu", root / "cpu,cpuacct", root / "cpuacct,cpu"):
                folders += _with_ancestors(mount, path)
    return folders


def _read(path: Path) -> Optional[str]:
    try:
        return path.read_text().strip()
    except OSError:
        return None


def _v2_quota(folder: Path) -> Optional[float]:
    text = _read(folder / "cpu.max")
    if not text:
        return None
    fields = text.split()
    if len(fields) != 2 or fields[0] == "max":
        return None
    try:
        quota, period = int(fields[0]), int(fields[1])
    except ValueError:
        return None
    return quota / period if quota > 0 and period > 0 else None


def _v1_quota(folder: Path) -> Optional[float]:
    quota_text, period_text = _read(folder / "cpu.cfs_quota_us"), _read(folder / "cpu.cfs_period_us")
    try:
        quota, period = int(quota_text or ""), int(period_text or "")
    except ValueError:
        return None
    return quota / period if quota > 0 and period > 0 else None
