"""Reading the parameter dataclasses' defaults and help text, for the N-panel and the command line."""

from __future__ import annotations

from dataclasses import MISSING, fields


def default(cls, name: str):
    """The default of field ``name`` of dataclass ``cls``."""
    f = _field(cls, name)
    return f.default if f.default is not MISSING else f.default_factory()


def help_text(cls, name: str) -> str:
    """The help text of field ``name`` of dataclass ``cls`` (its ``metadata["help"]``), with its default."""
    return _field(cls, name).metadata.get("help", "")


def _field(cls, name):
    for f in fields(cls):
        if f.name == name:
            return f
    raise KeyError(f"{cls.__name__} has no setting {name!r}")
