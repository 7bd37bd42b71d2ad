"""ruff, mypy --strict and the rules of the docs, run as tests."""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = sorted(p for p in (ROOT / "ros_ws" / "src").iterdir() if (p / "package.xml").is_file())
EXTRA = [ROOT / "tests", ROOT / "tools", ROOT / "benchmarks", ROOT / "docker"]


def test_ruff() -> None:
    proc = subprocess.run([sys.executable, "-m", "ruff", "check", "--output-format", "concise",
                           *map(str, PACKAGES + EXTRA)], cwd=ROOT, capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def mypy_groups() -> list[list[Path]]:
    """What `mypy --strict` checks, in runs without two files of one module name: everything in one run, but
    the conftest.py files beside the root's, one run each."""
    files = sorted({*(f for d in EXTRA for f in d.rglob("*.py")),
                    *(f for p in PACKAGES for f in (p / "test").rglob("*.py"))})
    code = [p / p.name for p in PACKAGES if (p / p.name).is_dir()]  # an interface package has no Python code
    main = [*code, ROOT / "conftest.py", *(f for f in files if f.name != "conftest.py")]
    return [main, *([f] for f in files if f.name == "conftest.py")]


def test_mypy() -> None:
    """mypy --strict (pyproject.toml) over the packages, their tests, tests/, tools/, benchmarks/ and docker/."""
    # a conftest.py checked alone finds the packages it imports on MYPYPATH; the main run has them as targets
    # (on MYPYPATH there, subgoal_bringup's launch/ folder would shadow the launch package)
    alone = {**os.environ, "MYPYPATH": os.pathsep.join(str(p) for p in PACKAGES)}
    failures: list[str] = []
    for i, group in enumerate(mypy_groups()):
        env = alone if len(group) == 1 else dict(os.environ)
        # a cache per group: mypy's incremental cache mixes up a package's submodules between runs that see
        # different sets of files ("Module has no attribute" on a fresh module)
        cache = ROOT / ".mypy_cache" / f"group{i}"
        proc = subprocess.run([sys.executable, "-m", "mypy", "--cache-dir", str(cache), *map(str, group)], cwd=ROOT,
                              env=env, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            failures.append(proc.stdout + proc.stderr)
    assert not failures, "\n".join(failures)


# --- the docs' rules (issue: a user's README, docs for the rest) ---------------------------------------------

README = ROOT / "README.md"
README_MAX_LINES = 200
# what the docs rules apply to: the README, the changelog, docs/ and every package's README
DOC_FILES = sorted({README, ROOT / "CHANGELOG.md", *(ROOT / "docs").rglob("*.md"),
                    *(ROOT / "ros_ws" / "src").glob("*/README.md")})
# headings of the README and docs/ must not name an issue (they describe the product, not its history)
HEADED_FILES = [README, *sorted((ROOT / "docs").rglob("*.md"))]
LINK = re.compile(r"(?<!!)\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)"
                  r"|!\[[^\]]*\]\(\s*<?([^)\s>]+)>?")
URL = re.compile(r"\b(?:https?|ftp|wss?)://[^\s)>\]`'\"]+", re.I)
# a service on loopback (a port may be a placeholder: http://127.0.0.1:PORT/status)
LOOPBACK_URL = re.compile(r"^(?:https?|wss?)://(?:127\.0\.0\.1|localhost|\[::1\])(?::[^/\s]*)?(?:/|$)", re.I)
ISSUE_HEADING = re.compile(r"^#{1,6}\s.*\bissues?\s*#?\d+", re.I | re.M)
FENCE = re.compile(r"^```.*?^```", re.M | re.S)


def _prose(path: Path) -> str:
    """The file without its fenced code blocks (a shell example may show anything)."""
    return FENCE.sub("", path.read_text(encoding="utf-8"))


def _links(path: Path) -> list[str]:
    return [a or b for a, b in LINK.findall(_prose(path))]


def test_doc_files_exist() -> None:
    for name in ("README.md", "CHANGELOG.md", "LICENSE", "docs/architecture.md", "docs/algorithm.md",
                 "docs/results.md", "docs/parameters.md", "docs/interfaces.md", "docs/testing.md"):
        assert (ROOT / name).is_file(), name


def test_readme_is_short() -> None:
    n = len(README.read_text(encoding="utf-8").splitlines())
    assert n <= README_MAX_LINES, f"README.md has {n} lines (at most {README_MAX_LINES}): move details to docs/"


def test_no_link_leaves_the_repository() -> None:
    """Links and addresses in the docs point into the repository (or at a service on loopback)."""
    bad: list[str] = []
    for path in DOC_FILES:
        rel = path.relative_to(ROOT)
        text = path.read_text(encoding="utf-8")
        for url in URL.findall(text):
            if not LOOPBACK_URL.match(url):
                bad.append(f"{rel}: {url}")
        for target in _links(path):
            if target.startswith(("#", "mailto:")) or URL.match(target):
                continue
            dest = (path.parent / target.split("#", 1)[0]).resolve()
            if not dest.is_relative_to(ROOT):
                bad.append(f"{rel}: {target} (outside the repository)")
        for m in re.finditer(r"(?<![\w/.])(\.\./)+[\w./-]+", text):
            dest = (path.parent / m.group(0)).resolve()
            if not dest.is_relative_to(ROOT):
                bad.append(f"{rel}: {m.group(0)} (outside the repository)")
    assert not bad, "\n".join(bad)


def test_every_relative_link_resolves() -> None:
    bad: list[str] = []
    for path in DOC_FILES:
        for target in _links(path):
            if target.startswith(("#", "mailto:")) or URL.match(target):
                continue
            if not (path.parent / target.split("#", 1)[0]).exists():
                bad.append(f"{path.relative_to(ROOT)}: {target}")
    assert not bad, "links to nothing:\n" + "\n".join(bad)


def test_no_heading_names_an_issue() -> None:
    bad = [f"{p.relative_to(ROOT)}: {m.group(0)}" for p in HEADED_FILES for m in ISSUE_HEADING.finditer(_prose(p))]
    assert not bad, "\n".join(bad)


def test_the_doc_rules_catch_what_they_are_for(tmp_path: Path) -> None:
    """The checks above would fail on the faults they exist for."""
    doc = tmp_path / "doc.md"
    doc.write_text("# Bags (issue 7)\n[a](../../outside.md) [b](missing.md) see https://example.org/x\n"
                   "```\n# issue 3 in a shell comment\n```\n[dash](http://127.0.0.1:8787/status) ws://localhost:PORT\n",
                   encoding="utf-8")
    assert ISSUE_HEADING.findall(_prose(doc)) == ["# Bags (issue 7"]
    assert _links(doc) == ["../../outside.md", "missing.md", "http://127.0.0.1:8787/status"]
    urls = URL.findall(doc.read_text(encoding="utf-8"))
    assert [u for u in urls if not LOOPBACK_URL.match(u)] == ["https://example.org/x"]
