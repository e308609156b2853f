"""studies/headline_edges.py reproduces its committed tables from the committed headline sweep file (the
bootstrap is seeded), and its errors hold the two ingredients it states (bootstrap, grid reading)."""

import math
from pathlib import Path

import headline_edges
import study_sweeps

ROOT = Path(__file__).resolve().parents[2]
BASE = ROOT / "studies" / "results" / "spectral_phase_diagram"


def _rows(path):
    return study_sweeps.commented_csv(path)[1]


def test_headline_edges_reproduce_the_committed_csv(tmp_path):
    headline_edges.main(["--out", str(tmp_path)])
    new, old = _rows(tmp_path / "headline_edges.csv"), _rows(BASE / "headline_edges.csv")
    assert len(new) == len(old) == 12
    for a, b in zip(new, old):
        for k in ("S", "tt_edge", "tt_se", "tt_error", "tu_edge", "tu_se", "tu_error"):
            assert math.isclose(float(a[k]), float(b[k]), rel_tol=1e-12, abs_tol=1e-12), (k, a[k], b[k])
        for e in ("tt", "tu"):
            se, err, lin, logit = (float(a[f"{e}_{k}"]) for k in ("se", "error", "edge", "logit"))
            assert math.isclose(err, math.hypot(se, lin - logit), rel_tol=1e-12)
    text = (tmp_path / "headline_edges.md").read_text()
    assert "## Trends over S" in text and "## The second route at S 10 and 30" in text


def test_the_q_max_8_edges_and_differences_reproduce_the_committed_files(tmp_path):
    q8 = ROOT / "studies" / "results" / "spectral_phase_diagram_q8"
    headline_edges.main(["--file", str(q8 / "spectral_phase_diagram_q8.nc"), "--out", str(tmp_path),
                         "--against", str(BASE / "spectral_phase_diagram.nc")])
    new, old = _rows(tmp_path / "headline_edges.csv"), _rows(q8 / "headline_edges.csv")
    assert len(new) == len(old) == 12
    for a, b in zip(new, old):
        for k in ("S", "tt_edge", "tt_error", "tu_edge", "tu_error"):
            assert math.isclose(float(a[k]), float(b[k]), rel_tol=1e-12, abs_tol=1e-12), (k, a[k], b[k])
    text = (tmp_path / "headline_edges.md").read_text()
    assert text.split("\n", 1)[1] == (q8 / "headline_edges.md").read_text().split("\n", 1)[1]   # all but the command
    assert "## Against `spectral_phase_diagram.nc` (q_max 6)" in text and "q_max 8; hydrodynamics" in text
