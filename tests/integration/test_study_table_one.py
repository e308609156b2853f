"""studies/table_one.py: every Delta of the chi = 10 setting gets its rows, and the LTV row it reads from the
committed trembling-window results agrees with the Hopf line computed here by harmonicvesicle.reduced.bifurcation
(an independent route to the table's lower edge)."""

import csv
import math

import table_one
from harmonicvesicle.reduced.bifurcation import HOPF, fixed_point_bifurcations


def test_table_one_rows_and_the_ltv_hopf_edge(tmp_path):
    table_one.main(["--out", str(tmp_path)])
    with open(tmp_path / "table_one.csv") as fh:
        next(fh)
        rows = list(csv.DictReader(fh))
    for d in table_one.DELTAS:
        sel = [r for r in rows if math.isclose(float(r["delta"]), d)]
        assert {"LTV", "KFM", "DBPVM"} <= {r["model"] for r in sel}, d
        ltv = next(r for r in sel if r["model"] == "LTV")
        S = table_one.S_of(table_one.CHI, d)
        hopf = min(row[0] for row in fixed_point_bifurcations(S, 0.0, 0.0, 4001) if int(row[1]) == HOPF)
        assert abs(float(ltv["lo"]) - hopf) < 2e-3, (d, ltv["lo"], hopf)
    text = (tmp_path / "table_one.md").read_text()
    assert text.count("## Delta") == 3 and "Noguchi-Gompper" in text
