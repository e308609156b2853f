"""Truncation keys: which modes exist and which term families are derived (no sympy here).

Stage: shared by codegen (derivation, emission) and the runtime loader, so
that the runtime can compute a kernel's content hash without sympy.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass

from . import CODEGEN_VERSION

__all__ = ["TruncationKey", "TruncationError", "HYDRODYNAMICS", "ENERGY_ORDERS"]

HYDRODYNAMICS = ("leading", "second")
ENERGY_ORDERS = (3, 4)


class TruncationError(ValueError):
    """A truncation key field is invalid or not derived; the message names the option and the range."""

    def __init__(self, option: str, value, allowed: str, extra: str = ""):
        self.option, self.value, self.allowed = option, value, allowed
        msg = f"{option} = {value!r} is not allowed; allowed: {allowed}"
        super().__init__(msg + (f" ({extra})" if extra else ""))


@dataclass(frozen=True)
class TruncationKey:
    """Which modes exist and which term families are derived."""

    q_max: int
    odd: bool = True
    symmetric_only: bool = False
    hydrodynamics: str = "leading"
    energy_order: int = 3

    def validate(self) -> "TruncationKey":
        if isinstance(self.q_max, bool) or not isinstance(self.q_max, int):
            raise TruncationError("--q-max", self.q_max, "an integer >= 2")
        if self.q_max < 2:
            raise TruncationError("--q-max", self.q_max, "an integer >= 2 (l = 0 is the volume, l = 1 the centroid)")
        if self.hydrodynamics not in HYDRODYNAMICS:
            raise TruncationError("--hydrodynamics", self.hydrodynamics, "leading|second")
        if self.hydrodynamics == "second":
            raise TruncationError("--hydrodynamics", self.hydrodynamics, "leading",
                                  "second-order hydrodynamics is not derived yet")
        if isinstance(self.energy_order, bool) or self.energy_order not in ENERGY_ORDERS:
            raise TruncationError("--energy-order", self.energy_order, "3|4")
        return self

    def as_dict(self) -> dict:
        d = asdict(self)
        d["codegen_version"] = CODEGEN_VERSION
        return d

    def canonical_json(self) -> str:
        return json.dumps(self.as_dict(), sort_keys=True, separators=(",", ":"))


    def sha256(self) -> str:
        return hashlib.sha256(self.canonical_json().encode()).hexdigest()

    def file_name(self) -> str:
        return (f"hvkernel_q{self.q_max}_{'odd' if self.odd else 'even'}_"
                f"{'sym' if self.symmetric_only else 'all'}_{self.hydrodynamics}_e{self.energy_order}_"
                f"{self.sha256()[:16]}.py")
