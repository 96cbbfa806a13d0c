"""The versions a run was made with, and the pinned set `make setup` installs (constraints.txt).

`versions()` goes into every run's config.yaml: Python and each direct dependency of the package as
installed (read from the package metadata, nothing imported). `python -m training.versions` prints those
dependencies as pins, the content of constraints.txt: after an upgrade that passes `make test`, write it
there (README, "Dependencies").
"""

from __future__ import annotations

import platform
import re
from importlib import metadata

PACKAGE = "fishstart"


def direct_dependencies(extras: tuple[str, ...] = ("test", "cluster")) -> list[str]:
    """Names of the package's requirements: the core ones and those of `extras`."""
    names = []
    for req in metadata.requires(PACKAGE) or []:
        extra = re.search(r"""extra\s*==\s*["']([^"']+)["']""", req)
        if extra is None or extra.group(1) in extras:
            names.append(re.match(r"[A-Za-z0-9._-]+", req).group(0))
    return names


def versions() -> dict[str, str]:
    """Python and the installed version of every core dependency."""
    found = {"python": platform.python_version()}
    for name in direct_dependencies(extras=()):
        found[name] = metadata.version(name)
    return found


def pins() -> str:
    """constraints.txt: each direct dependency (and the test tools) at its installed version, without
    local build labels (torch 2.13.0+cpu pins as 2.13.0, which the CPU wheel satisfies)."""
    lines = ["# The tested set `make setup` and CI install (pip -c). Regenerate after an upgrade that passes",
             "# `make test`:  .venv/bin/python -m training.versions > constraints.txt"]
    lines += [f"{name}=={metadata.version(name).split('+')[0]}" for name in direct_dependencies()]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(pins(), end="")
