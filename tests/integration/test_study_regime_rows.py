"""studies/regime_rows.py reproduces its committed table from the committed headline sweep files."""

import math
from pathlib import Path

import regime_rows
import study_sweeps

RESULTS = Path(__file__).resolve().parents[2] / "studies" / "results"


def _rows(path):
    return study_sweeps.commented_csv(path)[1]


def test_regime_rows_reproduce_the_committed_csv(tmp_path):
    regime_rows.main(["--out", str(tmp_path)])
    new, old = _rows(tmp_path / "regime_rows.csv"), _rows(RESULTS / "regime_rows" / "regime_rows.csv")
    assert len(new) == len(old) > 0
    for a, b in zip(new, old):
        assert (a["diagram"], a["kind"], a["what"], a["regime"], a["points"]) == \
            (b["diagram"], b["kind"], b["what"], b["regime"], b["points"])
        for k in ("value", "se"):
            x, y = float(a[k]), float(b[k])
            assert (math.isnan(x) and math.isnan(y)) or math.isclose(x, y, rel_tol=1e-12, abs_tol=1e-15), (a, b)
