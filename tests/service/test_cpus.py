"""``available_cpus``: the affinity mask and cgroup v1/v2 CPU quotas, read from a fake cgroup tree."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from seg2reg.service.rest.settings import ServiceSettings
from seg2reg.service.runtime.cpus import available_cpus, cgroup_cpu_quota


def _tree(tmp_path: Path, membership: str, files: dict[str, str]) -> tuple[Path, Path]:
    root = tmp_path / "cgroup"
    for relative, text in files.items():
        (root / relative).parent.mkdir(parents=True, exist_ok=True)
        (root / relative).write_text(text)
    root.mkdir(exist_ok=True)
    self_cgroup = tmp_path / "self_cgroup"
    self_cgroup.write_text(membership)
    return root, self_cgroup


@pytest.fixture
def sixty_four_cores(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(64)), raising=False)
    monkeypatch.setattr(os, "cpu_count", lambda: 64)


@pytest.mark.usefixtures("sixty_four_cores")
@pytest.mark.parametrize(
    ("membership", "files", "cpus"),
    [
        ("0::/\n", {"cpu.max": "200000 100000\n"}, 2),  # docker run --cpus 2, cgroup v2 namespace
        ("0::/\n", {"cpu.max": "150000 100000\n"}, 2),  # 1.5 CPUs round up
        ("0::/\n", {"cpu.max": "max 100000\n"}, 64),  # no quota
        ("0::/kubepods/pod1\n", {"cpu.max": "max 100000", "kubepods/pod1/cpu.max": "300000 100000"}, 3),
        ("0::/a/b\n", {"a/cpu.max": "100000 100000", "a/b/cpu.max": "400000 100000"}, 1),  # a parent's is smaller
        (
            "4:cpu,cpuacct:/\n0::/\n",
            {"cpu,cpuacct/cpu.cfs_quota_us": "400000", "cpu,cpuacct/cpu.cfs_period_us": "100000"},
            4,
        ),
        ("1:cpu:/docker/x\n", {"cpu/docker/x/cpu.cfs_quota_us": "-1", "cpu/docker/x/cpu.cfs_period_us": "100000"}, 64),
        (
            "1:cpu:/docker/x\n",
            {"cpu/docker/x/cpu.cfs_quota_us": "50000", "cpu/docker/x/cpu.cfs_period_us": "100000"},
            1,
        ),
        ("0::/\n", {}, 64),  # no files: no quota
        ("0::/\n", {"cpu.max": "garbage"}, 64),
    ],
)
def test_the_cgroup_quota_bounds_the_cpus(tmp_path: Path, membership: str, files: dict[str, str], cpus: int) -> None:
    root, self_cgroup = _tree(tmp_path, membership, files)
    assert available_cpus(root, self_cgroup) == cpus


def test_the_affinity_mask_bounds_the_cpus(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2}, raising=False)
    root, self_cgroup = _tree(tmp_path, "0::/\n", {"cpu.max": "800000 100000"})
    assert cgroup_cpu_quota(root, self_cgroup) == 8.0
    assert available_cpus(root, self_cgroup) == 3


def test_the_default_concurrency_follows_the_container_not_the_host(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, sixty_four_cores: None
) -> None:
    root, self_cgroup = _tree(tmp_path, "0::/\n", {"cpu.max": "200000 100000"})
    monkeypatch.setattr("seg2reg.service.rest.settings.available_cpus", lambda: available_cpus(root, self_cgroup))
    settings = ServiceSettings()
    assert settings.concurrency == 2 and settings.threads_per_inference == 1
    assert ServiceSettings(max_concurrent=1).threads_per_inference == 2
