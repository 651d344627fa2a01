"""Every ```python block of the README and of docs/*.md runs.

The blocks of one page run in order in one namespace, in a scratch working directory (so files a
block writes, such as ``runs/...``, go there). A block whose info string is ``python long`` runs
only in the slow suite (``-m slow``), together with the page's other blocks in order. Every block,
long or not, must compile.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAGES = sorted([ROOT / "README.md", *(p for p in (ROOT / "docs").rglob("*.md") if "_build" not in p.parts)])
FENCE = re.compile(r"^(?P<indent> *)(?P<ticks>`{3,})(?P<info>[^\n`]*)\n(?P<body>.*?)^(?P=indent)(?P=ticks) *$",
                   re.M | re.S)


def code_blocks(path: Path) -> list[tuple[int, str, str]]:
    """(line, info string, source) of each fenced block of ``path`` whose language is python."""
    text = path.read_text()
    blocks = []
    for match in FENCE.finditer(text):
        info = match["info"].strip()
        if info.split()[:1] == ["python"]:
            body = "\n".join(line[len(match["indent"]):] for line in match["body"].splitlines())
            blocks.append((text.count("\n", 0, match.start()) + 1, info, body))
    return blocks


def page_id(path: Path) -> str:
    return str(path.relative_to(ROOT))


WITH_BLOCKS = [p for p in PAGES if code_blocks(p)]
WITH_LONG = [p for p in WITH_BLOCKS if any(info == "python long" for _, info, _ in code_blocks(p))]


def run_page(path: Path, include_long: bool) -> None:
    namespace = {"__name__": "__docs__"}
    for line, info, source in code_blocks(path):
        if info == "python long" and not include_long:
            continue
        exec(compile(source, f"{path.name}:{line}", "exec"), namespace)


@pytest.fixture
def scratch(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")


def test_the_pages_have_python_blocks():
    names = {p.name for p in WITH_BLOCKS}
    assert {"README.md", "quickstart.md", "robot.md", "arm.md"} <= names, names


@pytest.mark.parametrize("path", PAGES, ids=page_id)
def test_blocks_compile(path):
    for line, info, source in code_blocks(path):
        assert info in ("python", "python long"), f"{path.name}:{line}: unknown info string {info!r}"
        compile(source, f"{path.name}:{line}", "exec")  # a SyntaxError fails the test


@pytest.mark.parametrize("path", WITH_BLOCKS, ids=page_id)
def test_blocks_run(path, scratch):
    run_page(path, include_long=False)


@pytest.mark.slow
@pytest.mark.parametrize("path", WITH_LONG, ids=page_id)
def test_blocks_run_with_long_ones(path, scratch):
    run_page(path, include_long=True)
