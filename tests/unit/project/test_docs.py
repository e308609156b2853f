"""The documentation: a short README whose links resolve, and a site that builds in strict mode.

The site is ``mkdocs.yml`` + ``docs/`` (``pip install -e ".[docs]"``). The build test fails, and does
not skip, when mkdocs or pymdown-extensions is missing: they are part of the ``test`` extra.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
README = ROOT / "README.md"
MAX_README_LINES = 200

# [text](target) and ![alt](target); the target ends at whitespace or the closing parenthesis
_LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")


def _relative_links(text: str) -> list[str]:
    text = re.sub(r"```.*?```", "", text, flags=re.S)          # no links inside code blocks
    text = re.sub(r"`[^`\n]*`", "", text)                      # nor in inline code
    out = []
    for target in _LINK.findall(text):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target, flags=re.I) or target.startswith("#"):
            continue                                           # http:, mailto:, in-page anchors
        out.append(target.split("#", 1)[0])
    return out


def test_readme_is_short():
    n = len(README.read_text(encoding="utf-8").splitlines())
    assert n <= MAX_README_LINES, f"README.md has {n} lines; at most {MAX_README_LINES} (move detail into docs/)"


def test_readme_relative_links_exist():
    links = _relative_links(README.read_text(encoding="utf-8"))
    assert links, "README.md links no file of the repository (the docs pages, a figure)"
    missing = [t for t in links if not (ROOT / t).exists()]
    assert not missing, f"README.md links files that do not exist: {missing}"


def test_link_parser_finds_links_and_skips_urls_and_code():
    text = ("see [a](docs/a.md#x) and ![f](img/f.png \"t\") or [w](https://x.org), [h](#top), "
            "`[c](not/a/link.md)`\n```\n[d](in/code.md)\n```\n")
    assert _relative_links(text) == ["docs/a.md", "img/f.png"]


def test_mkdocs_build_strict(tmp_path):
    site = tmp_path / "site"
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, (f"mkdocs build --strict failed (exit {proc.returncode}; "
                                  f"pip install -e \".[docs]\" if mkdocs is missing):\n{proc.stdout}\n{proc.stderr}")
    assert (site / "index.html").exists()
    assert (site / "physics" / "index.html").exists()


def test_scene_option_table_in_the_docs_is_the_schema():
    """docs/scene.md's table of the [model], [run] and [output] options is the one the schema generates
    (defaults, ranges and meanings are written once, in harmonicvesicle/config/scene.py)."""
    from harmonicvesicle.config import option_table

    text = (ROOT / "docs" / "scene.md").read_text(encoding="utf-8")
    begin, end = "<!-- option-table: begin -->\n", "\n<!-- option-table: end -->"
    assert begin in text and end in text
    committed = text.split(begin, 1)[1].split(end, 1)[0]
    assert committed == option_table(), "regenerate the table with harmonicvesicle.config.option_table()"


def test_schema_defaults_and_ranges_are_what_a_scene_file_gets():
    """An empty [run] table gives the dataclass defaults (one source), and an out-of-range value is refused
    with the range the table shows."""
    from harmonicvesicle.config import OPTION_TABLES, read_options
    from harmonicvesicle.errors import ParameterError as PE

    for where, cls in OPTION_TABLES.items():
        got = read_options(cls, {}, where, **({"path": "run.nc"} if where == "output" else {}))
        assert got == cls()
    with pytest.raises(PE, match=r"run.step_tolerance_rad = 0.7 is out of range; allowed: > 0 and <= 0.5"):
        read_options(OPTION_TABLES["run"], {"step_tolerance_rad": 0.7}, "run")
