"""Configuration errors: pydantic's validation errors, worded as ``<dotted key>: <reason>``.

Input echoed in a message is cut short (:func:`..fields.echo`, :func:`key_text`), so every
message stays one short line whatever the file holds.
"""

from __future__ import annotations

from pydantic import ValidationError

from ..earth.orbits import show_path
from ..fields import clip, echo, item_model

#: Longest key path (``a.b[2].c``) shown in a message, in characters.
MAX_KEY_TEXT = 100


class ConfigError(ValueError):
    """A configuration file that cannot be used; the message names the file and the key."""


def key_text(part) -> str:
    """One key as shown in a message: as written if short and printable, else its repr, cut."""
    text = str(part)
    return text if text.isprintable() and len(text) <= 60 else echo(text, 60)


def shown_path(path: str) -> str:
    """A file path as shown at the start of a message (``earth.orbits.show_path``: its repr
    if it is not printable, a very long one cut in the middle)."""
    return show_path(path)


def dotted(loc, prefix: str = "") -> str:
    """``("ground_stations", 0, "lat")`` -> ``ground_stations[0].lat``, after ``prefix``."""
    key = prefix
    for part in loc:
        if isinstance(part, int):
            key += f"[{part}]"
        else:
            key = f"{key}.{key_text(part)}" if key else key_text(part)
    return clip(key, MAX_KEY_TEXT)


def _known_keys(tp, loc) -> list[str]:
    """The keys of the section at ``loc`` (a path into the type ``tp``), sorted."""
    model = item_model(tp)
    for part in loc:
        if model is None:
            return []
        if isinstance(part, str):
            field = model.model_fields.get(part)
            model = item_model(field.annotation) if field is not None else None
    return sorted(model.model_fields) if model is not None else []


def _g(x) -> str:
    return str(x) if isinstance(x, int) else f"{x:g}"


def reason(err: dict, tp) -> str:
    """One pydantic error (``ValidationError.errors()`` item) in the project's words."""
    kind, value, ctx = err["type"], err.get("input"), err.get("ctx") or {}
    if kind == "extra_forbidden":
        return f"unknown key (known: {clip(', '.join(_known_keys(tp, err['loc'][:-1])), 200)})"
    if kind == "missing":
        return "required key is missing"
    if kind in ("greater_than_equal", "greater_than"):
        return f"{echo(value)} is below the minimum {_g(ctx.get('ge', ctx.get('gt')))}"
    if kind in ("less_than_equal", "less_than"):
        return f"{echo(value)} is above the maximum {_g(ctx.get('le', ctx.get('lt')))}"
    if kind == "literal_error":
        return f"{echo(value)} is not one of {ctx.get('expected')}"
    if kind in ("list_type", "tuple_type"):
        return f"expected a list, got {type(value).__name__}"
    if kind in ("model_type", "dict_type", "model_attributes_type"):
        return f"expected a mapping, got {type(value).__name__}"
    if kind in ("bool_type", "bool_parsing"):
        return f"expected true or false, got {echo(value)}"
    if kind.startswith(("int_", "float_")):
        return f"expected a number, got {echo(value)}"
    if kind.startswith("string_"):
        return f"expected a non-empty string, got {echo(value)}"
    return clip(err["msg"], 200)  # the schema's own checks (fields.py) are already worded


def first_error(exc: ValidationError, tp, prefix: str = "") -> str:
    """``<dotted key>: <reason>`` of the error to report first: an unknown key (often a typo
    that also explains the other errors), else the first in declaration order."""
    errors = exc.errors(include_url=False)
    err = min(errors, key=lambda e: (e["type"] != "extra_forbidden",
                                     e["type"] == "extra_forbidden" and dotted(e["loc"])))
    key = dotted(err["loc"], prefix)
    text = reason(err, tp)
    return f"{key}: {text}" if key else text
