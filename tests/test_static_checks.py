"""ruff and mypy over the whole code base run as tests."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = sorted(p for p in (ROOT / "ros_ws" / "src").iterdir() if (p / "package.xml").is_file())
EXTRA = [ROOT / "tests", ROOT / "tools", ROOT / "benchmarks"]


def test_ruff() -> None:
    proc = subprocess.run([sys.executable, "-m", "ruff", "check", "--output-format", "concise",
                           *map(str, PACKAGES + EXTRA)], cwd=ROOT, capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_mypy() -> None:
    targets = [str(p / p.name) for p in PACKAGES]
    proc = subprocess.run([sys.executable, "-m", "mypy", *targets], cwd=ROOT, capture_output=True, text=True,
                          check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
