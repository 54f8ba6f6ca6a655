"""Reads data files whose values carry provenance (``{value, source, note}``) into frozen dataclasses.

Every spec section is a frozen dataclass whose fields declare their allowed range in the field
metadata (``field(metadata=quantity(lo, hi))``). :func:`load_section` checks presence, type, range and
provenance of each key and raises one :class:`~aerial_tapearm.errors.SpecError` that names the file,
the dotted key and the allowed range.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from aerial_tapearm.errors import SpecError

SOURCES = ("paper", "derived", "assumed")

T = TypeVar("T")


@dataclass(frozen=True)
class Provenance:
    """Where a value comes from.

    Attributes:
        source: ``paper``, ``derived`` or ``assumed``.
        note: Free text: the reference, the derivation or the reason for the estimate.
    """

    source: str
    note: str = ""


def quantity(lo: float | None = None, hi: float | None = None, *, integer: bool = False, lo_open: bool = False) -> dict[str, Any]:
    """Field metadata for a spec quantity.

    Args:
        lo: Smallest allowed value, or ``None``.
        hi: Largest allowed value, or ``None``.
        integer: The value must be a whole number.
        lo_open: ``lo`` itself is not allowed (the value must be strictly greater).

    Returns:
        A metadata mapping for :func:`dataclasses.field`.
    """
    return {"lo": lo, "hi": hi, "integer": integer, "lo_open": lo_open}


def qfield(lo: float | None = None, hi: float | None = None, *, integer: bool = False, lo_open: bool = False) -> Any:
    """A dataclass field that holds a checked quantity (see :func:`quantity`)."""
    return field(metadata=quantity(lo, hi, integer=integer, lo_open=lo_open))


def range_text(meta: dict[str, Any]) -> str:
    """The allowed range of a field as text, e.g. ``(0, 1]`` or ``[0.01, inf)``."""
    lo, hi = meta.get("lo"), meta.get("hi")
    left = "(" if (lo is None or meta.get("lo_open")) else "["
    lo_s = "-inf" if lo is None else f"{lo:g}"
    hi_s = "inf" if hi is None else f"{hi:g}"
    right = ")" if hi is None else "]"
    kind = "whole number in " if meta.get("integer") else ""
    return f"{kind}{left}{lo_s}, {hi_s}{right}"


def read_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file, turning a syntax error into a one-line :class:`SpecError`.

    Args:
        path: The file.

    Returns:
        The parsed document.
    """
    p = Path(path)
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise SpecError(p, "", "file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(p, "", f"not valid TOML: {exc}") from None


def check_number(path: object, key: str, value: Any, meta: dict[str, Any]) -> float | int:
    """Check one number against a field's range; return it as float (or int for integer fields).

    Raises:
        SpecError: naming ``path`` and ``key`` with the allowed range.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SpecError(path, key, f"must be a number in {range_text(meta)}, got {value!r}")
    if not math.isfinite(value):
        raise SpecError(path, key, f"must be a finite number in {range_text(meta)}, got {value!r}")
    if meta.get("integer"):
        if float(value) != int(value):
            raise SpecError(path, key, f"must be a {range_text(meta)}, got {value!r}")
        value = int(value)
    lo, hi = meta.get("lo"), meta.get("hi")
    too_low = lo is not None and (value <= lo if meta.get("lo_open") else value < lo)
    too_high = hi is not None and value > hi
    if too_low or too_high:
        raise SpecError(path, key, f"= {value!r} is outside the allowed range {range_text(meta)}")
    return value if meta.get("integer") else float(value)


def load_section(cls: type[T], table: Any, path: object, prefix: str, provenance: dict[str, Provenance] | None = None) -> T:
    """Build a frozen dataclass section from a TOML table of provenance-carrying quantities.

    Args:
        cls: The dataclass; every field must carry :func:`quantity` metadata.
        table: The TOML table (``{key: {value, source, note}}``; a bare number is accepted when
            ``provenance`` is ``None``, for files without provenance such as scenarios).
        path: The file, for error messages.
        prefix: The dotted section name, for error messages (``tape``).
        provenance: If given, filled with ``{"tape.thickness_m": Provenance(...)}`` and provenance is required.

    Returns:
        An instance of ``cls``.
    """
    if not isinstance(table, dict):
        raise SpecError(path, prefix, f"must be a table, got {type(table).__name__}")
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(table) - names)
    if unknown:
        raise SpecError(path, f"{prefix}.{unknown[0]}", f"unknown key; allowed keys: {', '.join(sorted(names))}")
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        key = f"{prefix}.{f.name}"
        if f.name not in table:
            if f.default is not dataclasses.MISSING:
                continue
            raise SpecError(path, key, f"missing; expected a value in {range_text(dict(f.metadata))}")
        raw = table[f.name]
        if isinstance(raw, dict):
            extra = sorted(set(raw) - {"value", "source", "note"})
            if extra:
                raise SpecError(path, key, f"unknown field {extra[0]!r}; a quantity has value, source, note")
            if "value" not in raw:
                raise SpecError(path, key, "has no 'value'")
            src = raw.get("source")
            if provenance is not None:
                if src not in SOURCES:
                    raise SpecError(path, f"{key}.source", f"must be one of {', '.join(SOURCES)}, got {src!r}")
                provenance[key] = Provenance(source=src, note=str(raw.get("note", "")))
            number = raw["value"]
        else:
            if provenance is not None:
                raise SpecError(path, key, "must be a table {value = ..., source = \"paper|derived|assumed\", note = \"...\"}")
            number = raw
        values[f.name] = check_number(path, key, number, dict(f.metadata))
    return cls(**values)


def check_document(doc: dict[str, Any], path: object, schema: str, known_keys: set[str]) -> str:
    """Check a data file's header: its schema, that every top-level key is known, and its name.

    Args:
        doc: The parsed TOML.
        path: The file, for error messages.
        schema: The schema string the file must declare.
        known_keys: The top-level keys allowed.

    Returns:
        The document's ``name``.

    Raises:
        SpecError: naming the file and the key.
    """
    if doc.get("schema") != schema:
        raise SpecError(path, "schema", f"must be {schema!r}, got {doc.get('schema')!r}")
    for key in doc:
        if key not in known_keys:
            raise SpecError(path, key, f"unknown key; allowed: {', '.join(sorted(known_keys))}")
    name = doc.get("name")
    if not isinstance(name, str) or not name:
        raise SpecError(path, "name", "must be a non-empty string")
    return name
