"""The compiled backend of the search: `aastar_native`, built by the set-up beside this package.

`available()` says whether it is installed; `run.search_backend` picks it for backend "auto" when it is.
"""

from __future__ import annotations

_module = None
_error: str | None = None


def _load():
    global _module, _error
    if _module is None and _error is None:
        try:
            from aastar_native import _search

            _module = _search
        except ImportError as exc:
            _error = f"{type(exc).__name__}: {exc}"
    return _module


def available() -> bool:
    """Return whether the compiled search imports."""
    return _load() is not None


def import_error() -> str | None:
    """Return why the compiled search does not import (None when it does)."""
    _load()
    return _error
