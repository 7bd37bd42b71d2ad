"""Reading a Dockerfile without building it (tests/test_packaging.py, tests/test_image.py)."""
from __future__ import annotations

from pathlib import Path


def dockerfile_instructions(path: Path) -> list[str]:
    """A Dockerfile's instructions, continuation lines joined, comments and blank lines dropped."""
    out: list[str] = []
    pending = ""
    for line in path.read_text().splitlines():
        if line.lstrip().startswith("#") or not line.strip():
            continue
        pending += line.rstrip("\\").strip() + " "
        if not line.endswith("\\"):
            out.append(pending.strip())
            pending = ""
    return out
