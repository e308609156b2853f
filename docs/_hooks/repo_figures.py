"""MkDocs hook: make the committed result figures part of the site.

The figures live beside the data that produced them (``studies/results/``,
``benchmarks/results/``), outside ``docs/``. A page links them by their path
relative to the page, ``![...](../studies/results/x/x.png)``, which is right when
the markdown is read in the repository. For the site this hook adds every PNG of
those folders under ``repo/`` and rewrites such links to ``repo/...``, so that
``mkdocs build --strict`` resolves them and nothing is copied into ``docs/``.
Only PNG files are added: link a result's markdown or data file as a plain code
path (``studies/results/x/x.md``), not as a markdown link.
"""

from __future__ import annotations

import re
from pathlib import Path

from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parents[2]
FOLDERS = ("studies/results", "benchmarks/results")
PREFIX = "repo/"
_LINK = re.compile(r"\]\(\.\./((?:studies|benchmarks)/results/[^)\s]+\.png)\)")


def on_files(files, config):
    for folder in FOLDERS:
        for path in sorted((ROOT / folder).rglob("*.png")):
            rel = path.relative_to(ROOT).as_posix()
            if "/quick/" in f"/{rel}":          # git-ignored smoke-test output, not part of a clean clone
                continue
            files.append(File.generated(config, PREFIX + rel, abs_src_path=str(path)))
    return files


def on_page_markdown(markdown, page, config, files):
    if "/" in page.file.src_uri:                 # every page sits at the top of docs/; nothing else to rewrite
        return markdown
    return _LINK.sub(lambda m: f"]({PREFIX}{m.group(1)})", markdown)
