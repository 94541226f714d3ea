"""Typed options from a URL's query (shared by the handlers; not a scheme)."""

from __future__ import annotations

import tomllib
from typing import Any

__all__ = ["parse_value", "query_float", "query_int"]


def parse_value(text: str) -> Any:
    """A command-line or URL value as TOML reads it: 0.01 → float, 2 → int, true → bool, cm →
    the string 'cm'."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def query_int(
    query: dict[str, str], key: str, default: int | None, *, error: type[Exception] = ValueError
) -> int | None:
    """`query[key]` as an int (`default` when absent); a non-integer raises `error` naming it."""
    if key not in query:
        return default
    try:
        return int(query[key])
    except ValueError as err:
        msg = f"{key} must be an integer, got {query[key]!r}"
        raise error(msg) from err


def query_float(query: dict[str, str], key: str) -> float | None:
    v = query.get(key)
    return None if v is None else float(v)
