"""The skill sets shipped with the package (``dads/pretrained``, package data): found by name
wherever dads is installed (``dads.load("ant-xy")``, ``dads plan --run ant-xy``)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

OUT_ROOT = Path("dads-out")
"""Where a command's outputs go by default for a shipped skill set (``dads-out/NAME/...`` under
the current directory): never into the installed package."""


def shipped_dir() -> Path:
    """The directory of the shipped skill sets."""
    return Path(str(resources.files("dads") / "pretrained"))


def shipped() -> tuple[str, ...]:
    """The names of the shipped skill sets."""
    d = shipped_dir()
    return tuple(sorted(p.name for p in d.iterdir() if (p / "config.json").is_file())) if d.is_dir() else ()


def find(path_or_name: str | Path) -> Path | None:
    """The shipped skill set's directory when ``path_or_name`` names one and is not a path that
    exists (a path that exists wins), else None."""
    if Path(path_or_name).exists():
        return None
    name = str(path_or_name)
    return shipped_dir() / name if name in shipped() else None
