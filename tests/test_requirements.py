"""requirements.txt is the pip-compile (with hashes) of requirements.in, and make setup installs it
with --require-hashes on the Python version both state (docs/dependencies.md). No network."""
from __future__ import annotations

import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s\\;]+)")
HASH = re.compile(r"--hash=sha256:([0-9a-f]{64})\b")


def canonical(name: str) -> str:
    """PEP 503 normalised project name."""
    return re.sub(r"[-_.]+", "-", name).lower()


@dataclass
class Pinned:
    version: str
    hashes: list[str] = field(default_factory=list)
    via: list[str] = field(default_factory=list)


def top_level() -> dict[str, str]:
    """requirements.in: name -> exact version (every line must be an exact pin)."""
    pins: dict[str, str] = {}
    for n, raw in enumerate((ROOT / "requirements.in").read_text().splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        m = PIN.match(line)
        assert m and m.end() == len(line), f"requirements.in:{n}: not an exact pin name==version: {raw!r}"
        assert canonical(m.group(1)) not in pins, f"requirements.in:{n}: {m.group(1)} listed twice"
        pins[canonical(m.group(1))] = m.group(2)
    return pins


def compiled() -> tuple[dict[str, Pinned], str]:
    """requirements.txt as pip-compile writes it: pins, their hashes and 'via' comments; the header."""
    text = (ROOT / "requirements.txt").read_text()
    pins: dict[str, Pinned] = {}
    current: Pinned | None = None
    in_via = False
    for raw in text.splitlines():
        if m := PIN.match(raw):
            current = Pinned(m.group(2), HASH.findall(raw))
            assert canonical(m.group(1)) not in pins, f"requirements.txt: {m.group(1)} pinned twice"
            pins[canonical(m.group(1))] = current
            in_via = False
            continue
        stripped = raw.strip()
        if current is None:
            continue
        if stripped.startswith("--hash="):
            current.hashes += HASH.findall(stripped)
        elif stripped.startswith("# via"):
            rest = stripped[len("# via"):].strip()
            in_via = not rest
            if rest:
                current.via.append(rest)
        elif in_via and stripped.startswith("#   "):
            current.via.append(stripped[4:].strip())
        else:
            in_via = False
    return pins, text


def test_every_top_level_pin_is_compiled_with_hashes() -> None:
    pins, _ = compiled()
    for name, version in top_level().items():
        assert name in pins, f"{name} is in requirements.in but not in requirements.txt: re-run pip-compile"
        assert pins[name].version == version, (
            f"{name}: requirements.in pins {version}, requirements.txt {pins[name].version}: re-run pip-compile")
        assert "-r requirements.in" in pins[name].via, f"{name}: not marked as from requirements.in"


def test_every_compiled_pin_has_hashes_and_is_needed() -> None:
    """Nothing in requirements.txt that requirements.in does not (transitively) require."""
    pins, text = compiled()
    header = text.split("\n\n", 1)[0]
    assert "pip-compile" in header and "--generate-hashes" in header, "requirements.txt header is not pip-compile's"
    top = top_level()
    for name, pin in pins.items():
        assert pin.hashes, f"{name}=={pin.version} has no --hash in requirements.txt"
        assert pin.via, f"{name}: no 'via' comment (hand-edited requirements.txt?)"
        for source in pin.via:
            if source == "-r requirements.in":
                assert name in top, f"{name}: marked as from requirements.in, which does not list it"
            else:
                assert canonical(source) in pins, f"{name}: required via {source}, which is not pinned"
    # every pin is reachable from requirements.in through the 'via' graph
    reached = set(top)
    changed = True
    while changed:
        changed = False
        for name, pin in pins.items():
            if name not in reached and any(canonical(s) in reached for s in pin.via if s != "-r requirements.in"):
                reached.add(name)
                changed = True
    assert set(pins) == reached, f"not needed by requirements.in: {sorted(set(pins) - reached)}"


def test_make_setup_requires_hashes_and_the_stated_python() -> None:
    makefile = (ROOT / "Makefile").read_text()
    assert re.search(r"pip install .*--require-hashes -r requirements\.txt", makefile)
    required = re.search(r"^PYTHON_REQUIRED := (\d+\.\d+)$", makefile, re.M)
    assert required, "Makefile: no PYTHON_REQUIRED"
    assert f"Python: {required.group(1)}" in (ROOT / "requirements.in").read_text()
    assert f"Python {required.group(1)}" in (ROOT / "README.md").read_text()
    assert "{}.{}".format(*sys.version_info[:2]) == required.group(1), "the test venv is not on the required Python"
