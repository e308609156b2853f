"""One vocabulary for the regimes: codes, names, colours and the CF flag attributes of every file.

Stage: observe (imports numpy only); shared by the reduced models, the observers, the run, the sweeps,
the report and the studies. A regime is stored as an integer code with CF ``flag_values`` /
``flag_meanings``; every file uses the codes below, and every figure the colours of
:data:`REGIME_COLORS` (those of the phase diagrams).
"""

from __future__ import annotations

import numpy as np

__all__ = ["UNDETERMINED", "TT", "TR", "TU", "TT_NEGATIVE_PSI", "REGIME_NAMES", "REGIME_FLAG_VALUES",
           "REGIME_FLAG_MEANINGS", "REGIME_COLORS", "regime_name", "regime_color", "flag_attrs"]

UNDETERMINED, TT, TR, TU, TT_NEGATIVE_PSI = -1, 0, 1, 2, 3
REGIME_NAMES = {UNDETERMINED: "undetermined", TT: "TT", TR: "TR", TU: "TU", TT_NEGATIVE_PSI: "TT_negative_psi"}
REGIME_FLAG_VALUES = np.array(sorted(REGIME_NAMES), dtype=np.int8)
REGIME_FLAG_MEANINGS = " ".join(REGIME_NAMES[c] for c in sorted(REGIME_NAMES))
#: the one colour of each regime in every figure (phase diagrams, profiles, reports; from Paul Tol's
#: colour-blind-safe palettes): TT blue, TR orange, TU green, TT with negative psi purple,
#: undetermined grey
REGIME_COLORS = {UNDETERMINED: "#bbbbbb", TT: "#4477aa", TR: "#ee7733", TU: "#228833", TT_NEGATIVE_PSI: "#aa3377"}


def regime_name(code) -> str:
    """The name of a regime code (``undetermined`` for anything unknown)."""
    return REGIME_NAMES.get(int(code), "undetermined")


def regime_color(code, default: str = "k") -> str:
    """The colour of a regime code in every figure (``default`` for anything unknown)."""
    return REGIME_COLORS.get(int(code), default)


def flag_attrs(dtype=np.int32) -> dict:
    """CF attributes of a regime variable stored with integer type ``dtype``."""
    return {"flag_values": REGIME_FLAG_VALUES.astype(dtype), "flag_meanings": REGIME_FLAG_MEANINGS}
