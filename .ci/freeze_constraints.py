"""Write ``constraints.txt``: the installed version of every runtime dependency of seg2reg.

The runtime is the base package and its ``mesh`` extra (what the Docker image installs) and ``heic`` extra, with
their dependencies' dependencies, as installed in this environment (``pip freeze`` restricted to
them). The Dockerfile and ``.ci/run`` install with ``-c constraints.txt``, so a broken upstream
release cannot reach the image or CI unnoticed; rerun this after a deliberate upgrade:

    python .ci/freeze_constraints.py            # writes constraints.txt at the repository root
    python .ci/freeze_constraints.py --check    # exit 1 when constraints.txt differs
"""

from __future__ import annotations

import argparse
import sys
from importlib.metadata import PackageNotFoundError, distribution
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]
TARGET = ROOT / "constraints.txt"
EXTRAS = ("mesh", "heic")
HEADER = "# Runtime dependencies of seg2reg (base + mesh and heic extras), pinned: python .ci/freeze_constraints.py\n"


def _requirements(name: str, extras: tuple[str, ...]) -> list[Requirement]:
    """The requirements of an installed distribution that apply here with ``extras``."""
    found = []
    for line in distribution(name).requires or []:
        requirement = Requirement(line)
        if requirement.marker is None or any(requirement.marker.evaluate({"extra": extra}) for extra in ("", *extras)):
            found.append(requirement)
    return found


def runtime_versions() -> dict[str, str]:
    """{canonical name: installed version} of seg2reg's runtime closure (seg2reg itself excluded)."""
    versions: dict[str, str] = {}
    pending = [(requirement, tuple(requirement.extras)) for requirement in _requirements("seg2reg", EXTRAS)]
    seen: set[tuple[str, tuple[str, ...]]] = set()
    while pending:
        requirement, extras = pending.pop()
        key = (canonicalize_name(requirement.name), tuple(sorted(extras)))
        if key in seen:
            continue
        seen.add(key)
        try:
            versions[key[0]] = distribution(requirement.name).version
        except PackageNotFoundError as exc:
            raise SystemExit(f"{requirement.name} (needed by seg2reg's runtime) is not installed") from exc
        pending += [(child, tuple(child.extras)) for child in _requirements(requirement.name, extras)]
    return versions


def render() -> str:
    return HEADER + "".join(f"{name}=={version}\n" for name, version in sorted(runtime_versions().items()))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare with constraints.txt instead of writing it")
    args = parser.parse_args()
    text = render()
    if args.check:
        if TARGET.read_text() != text:
            print(f"{TARGET.name} differs from the installed runtime dependencies", file=sys.stderr)
            return 1
        return 0
    TARGET.write_text(text)
    print(f"wrote {TARGET} ({text.count(chr(10)) - 1} packages)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
