"""The API page of the top-level namespace names every name ``import torchlatent`` exports."""

from __future__ import annotations

import re
from pathlib import Path

import torchlatent

PAGE = Path(__file__).resolve().parents[2] / "docs" / "api" / "torchlatent.md"


def test_the_table_names_every_export():
    text = PAGE.read_text()
    rows = [line for line in text.splitlines() if line.startswith("| `")]
    named = {name for row in rows for name in re.findall(r"`(\w+)`", row.split("|")[1])}
    assert named == set(torchlatent.__all__), (set(torchlatent.__all__) - named, named - set(torchlatent.__all__))


def test_the_page_documents_the_module():
    assert ".. automodule:: torchlatent\n" in PAGE.read_text()
