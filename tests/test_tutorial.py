"""docs/tutorial.md runs: every ```python block, in order in one namespace, prints exactly the
```text block under it (the seed's exercises, the shadow question, the pitfall, the K-Omega
picture), so the tutorial cannot drift from the code."""

import contextlib
import io
import re
from pathlib import Path

import pytest

TUTORIAL = Path(__file__).resolve().parents[1] / "docs" / "tutorial.md"
BLOCK = re.compile(r"```python\n(.*?)```\n+```text\n(.*?)```", re.S)


def _blocks():
    text = TUTORIAL.read_text()
    pairs = BLOCK.findall(text)
    assert len(pairs) == text.count("```python"), "every python block needs a text block under it"
    return pairs


def test_tutorial_blocks_print_what_the_page_says(tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    monkeypatch.chdir(tmp_path)  # the figures the blocks write land here
    namespace = {}
    pairs = _blocks()
    assert len(pairs) >= 7
    for i, (code, expected) in enumerate(pairs):
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            exec(compile(code, f"{TUTORIAL.name} block {i + 1}", "exec"), namespace)
        got = [line.rstrip() for line in out.getvalue().strip().splitlines()]
        assert got == [line.rstrip() for line in expected.strip().splitlines()], f"block {i + 1}"
    assert (tmp_path / "pitfall.png").stat().st_size > 0 and (tmp_path / "kw.png").exists()


def test_the_seed_numbers_are_on_the_page():
    text = TUTORIAL.read_text()
    for number in ("4.189e-05 sr", "2.32 stops", "80.0%", "184,954", "r = 7.49", "ratio 2.429"):
        assert number in text, number
