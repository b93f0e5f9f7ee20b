"""The product, its docs and its comments speak of the product: a target is named by what it is, never by a
tracker's issue number (an internal word a user cannot look up)."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TRACKER_NUMBER = re.compile(r"\bissues? ?#?\d+", re.IGNORECASE)


def test_no_tracker_issue_numbers_in_the_product_docs_or_tests():
    files = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"], cwd=REPO,
                           capture_output=True, text=True, check=True).stdout.split()
    found = []
    for name in files:
        path = REPO / name
        if path.suffix not in {".py", ".md", ".txt", ".toml", ".json", ".ini", ".cfg", ""} or not path.is_file():
            continue
        try:
            text = path.read_text(encoding="utf-8")
        except (UnicodeDecodeError, OSError):
            continue
        for n, line in enumerate(text.splitlines(), 1):
            if TRACKER_NUMBER.search(line) and "TRACKER_NUMBER" not in line:
                found.append(f"{name}:{n}: {line.strip()[:100]}")
    assert not found, "tracker numbers in the product:\n" + "\n".join(found)
