"""The README and docs/ show only pictures the repository holds, and link only to files it holds."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
_LINK = re.compile(r"(!?)\[[^\]]*\]\(([^)\s#]+)(?:#[^)]*)?\)")


def _local_targets(document: Path) -> list[tuple[bool, str]]:
    found = []
    for image, target in _LINK.findall(document.read_text()):
        if "://" in target or target.startswith("mailto:"):
            continue
        found.append((image == "!", target))
    return found


def _tracked() -> set[str] | None:
    try:
        listed = subprocess.run(
            ["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True, timeout=30
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return None  # not a git checkout (an unpacked sdist): the files' existence is checked alone
    return {name for name in listed.decode().split("\0") if name}


@pytest.mark.parametrize("document", DOCUMENTS, ids=lambda path: path.relative_to(ROOT).as_posix())
def test_every_linked_file_and_picture_is_in_the_repository(document: Path) -> None:
    tracked = _tracked()
    missing = []
    for image, target in _local_targets(document):
        path = (document.parent / target).resolve()
        relative = path.relative_to(ROOT).as_posix() if path.is_relative_to(ROOT) else target
        if not path.exists():
            missing.append(f"{target} (missing)")
        elif image and tracked is not None and relative not in tracked:
            missing.append(f"{target} (not committed: is it ignored?)")
        elif image and path.stat().st_size > 300_000:
            missing.append(f"{target} ({path.stat().st_size} bytes: keep a figure under 300 kB)")
    assert not missing, f"{document.name}: " + ", ".join(missing)


def test_the_link_pattern_finds_pictures_and_links() -> None:
    text = "see ![a](docs/figures/a.png) and [b](docs/b.md#x), not [c](https://x.org/c.png)"
    assert _LINK.findall(text) == [
        ("!", "docs/figures/a.png"),
        ("", "docs/b.md"),
        ("", "https://x.org/c.png"),
    ]
