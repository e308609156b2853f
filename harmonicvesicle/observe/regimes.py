"""One vocabulary for the regimes: codes, names and the CF flag attributes of every file.

Stage: shared by the reduced models, the observers, the run, the sweeps, the
report and the studies. A regime is stored as an integer code with CF
``flag_values`` / ``flag_meanings``; every file uses the codes below.
"""

from __future__ import annotations

import numpy as np

__all__ = ["UNDETERMINED", "TT", "TR", "TU", "TT_NEGATIVE_PSI", "REGIME_NAMES", "REGIME_FLAG_VALUES",
           "REGIME_FLAG_MEANINGS", "regime_name", "flag_attrs"]

UNDETERMINED, TT, TR, TU, TT_NEGATIVE_PSI = -1, 0, 1, 2, 3
REGIME_NAMES = {UNDETERMINED: "undetermined", TT: "TT", TR: "TR", TU: "TU", TT_NEGATIVE_PSI: "TT_negative_psi"}
REGIME_FLAG_VALUES = np.array(sorted(REGIME_NAMES), dtype=np.int8)
REGIME_FLAG_MEANINGS = " ".join(REGIME_NAMES[c] for c in sorted(REGIME_NAMES))


def regime_name(code) -> str:
    """The name of a regime code (``undetermined`` for anything unknown)."""
    return REGIME_NAMES.get(int(code), "undetermined")


def flag_attrs(dtype=np.int32) -> dict:
    """CF attributes of a regime variable stored with integer type ``dtype``."""
    return {"flag_values": REGIME_FLAG_VALUES.astype(dtype), "flag_meanings": REGIME_FLAG_MEANINGS}
