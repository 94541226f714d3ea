"""Sources by URL: one handler module per scheme, found by name (as pyserial does)."""

from __future__ import annotations

import sys

import pytest

from drivers.url import open_source, schemes
from drivers.urlhandler import SourceError, handler_name


def test_scheme_names_map_to_handler_modules() -> None:
    assert handler_name("lms+socket") == "lms_socket"
    assert handler_name("npz") == "npz"
    assert schemes() == ["carmen", "lms", "lms+socket", "npz", "replay", "sim", "uos"]


def test_an_unknown_scheme_lists_every_scheme() -> None:
    with pytest.raises(SourceError) as err:
        open_source("ftp://host/x")
    text = str(err.value)
    assert "unknown scheme 'ftp'" in text
    assert "known: carmen, lms, lms+socket, npz, replay, sim, uos" in text


def test_a_handler_that_fails_to_import_raises_its_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "drivers.urlhandler.replay", None)  # import blocked
    with pytest.raises(ImportError, match=r"drivers\.urlhandler\.replay"):
        open_source("replay://run.mcap")
