"""One schema for the options of a scene: each field's default, type, allowed range and meaning, once.

Stage: config. The option tables of a scene (``[model]``, ``[run]``, ``[output]``) are frozen dataclasses
whose fields carry an :class:`Option` in their metadata (:func:`option`); :func:`read_options` validates a
table of a scene file against it (every error names the field, the value and the allowed range), and
:func:`field_table` writes the documentation's table of those fields from the same source
(``harmonicvesicle.config.option_table()``; ``docs/scene.md`` holds it between markers and a test keeps
the two equal). May import only the standard library and harmonicvesicle.errors.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

from harmonicvesicle.errors import ParameterError


@dataclass(frozen=True)
class Option:
    """The rule of one option: ``kind`` "int", "float", "bool", "choice" or "str"; a range for numbers
    (``lower`` exclusive unless ``lower_open`` is false, ``upper`` inclusive); ``choices`` for a choice;
    ``doc`` what it means; ``default_doc`` how the default is found where it is not a constant."""

    kind: str
    doc: str
    lower: float | None = None
    lower_open: bool = True
    upper: float | None = None
    choices: tuple = ()
    default_doc: str = ""

    def allowed(self) -> str:
        """The allowed values in words (as the error messages and the docs give them)."""
        if self.kind == "bool":
            return "true or false"
        if self.kind == "choice":
            names = [repr(c) for c in self.choices]
            return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " or " + names[-1]
        rng = []
        if self.lower is not None:
            rng.append(f"{'>' if self.lower_open else '>='} {self.lower:g}")
        if self.upper is not None:
            rng.append(f"<= {self.upper:g}")
        return " and ".join(rng)

    def read(self, table: Mapping, key: str, where: str, default):
        """The value of ``key`` in ``table`` (``default`` when absent), checked against the rule."""
        if key not in table:
            return default
        v = table[key]
        name = f"{where}.{key}"
        if self.kind == "bool":
            if not isinstance(v, bool):
                raise ParameterError(name, v, "true or false", f"{name} = {v!r} must be true or false")
            return v
        if self.kind == "choice":
            if v not in self.choices:
                raise ParameterError(name, v, self.allowed())
            return v
        if self.kind == "str":
            if not isinstance(v, str):
                raise ParameterError(name, v, "a string")
            return v
        return check_number(name, v, integer=self.kind == "int", lower=self.lower, lower_open=self.lower_open,
                            upper=self.upper)


def check_number(name: str, v: Any, *, integer: bool = False, lower=None, lower_open=True, upper=None):
    """``v`` if it is a (finite, integer where asked) number in the range, else a ParameterError naming it."""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not isinstance(v, int)):
        raise ParameterError(name, v, "an integer" if integer else "a number",
                             f"{name} = {v!r} must be {'an integer' if integer else 'a number'}")
    ok = math.isfinite(v)
    rng = []
    if lower is not None:
        ok = ok and (v > lower if lower_open else v >= lower)
        rng.append(f"{'>' if lower_open else '>='} {lower:g}")
    if upper is not None:
        ok = ok and v <= upper
        rng.append(f"<= {upper:g}")
    if not ok:
        raise ParameterError(name, v, " and ".join(rng) or "finite",
                             f"{name} = {v!r} is out of range; allowed: {' and '.join(rng) or 'finite numbers'}")
    return v


def option(default, kind: str, doc: str, **rule):
    """A dataclass field with its default and its :class:`Option`."""
    return field(default=default, metadata={"option": Option(kind, doc, **rule)})


def options_of(cls) -> list:
    """(name, default, Option) of every field of an option table."""
    return [(f.name, f.default, f.metadata["option"]) for f in dataclasses.fields(cls)]


def read_options(cls, table: Mapping, where: str, **given):
    """An option table from a scene file's table, every field validated by its Option (``given`` overrides
    fields that a caller checks by rules of its own)."""
    values = {name: opt.read(table, name, where, default) for name, default, opt in options_of(cls)
              if name not in given}
    return cls(**values, **given)


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, float) and v.is_integer():
        return f"{v:g}"
    return repr(v)


def field_table(tables: Mapping[str, type]) -> str:
    """The markdown table of every option of the given tables (``{"model": ModelOptions, ...}``)."""
    rows = ["| field | meaning | default | allowed |", "|---|---|---|---|"]
    for where, cls in tables.items():
        for name, default, opt in options_of(cls):
            shown = opt.default_doc or _fmt(default)
            rows.append(f"| `{where}.{name}` | {opt.doc} | {shown} | {opt.allowed() or 'any'} |")
    return "\n".join(rows)
