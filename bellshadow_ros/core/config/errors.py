"""Configuration errors: pydantic's validation errors, worded as ``<dotted key>: <reason>``.

Input echoed in a message is cut short (:func:`..fields.echo`, :func:`key_text`), so every
message stays one short line whatever the file holds.
"""

from __future__ import annotations

from pydantic import ValidationError

from ..earth.orbits import show_path
from ..fields import clip, echo, reason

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




def first_error(exc: ValidationError, tp, prefix: str = "") -> str:
    """``<dotted key>: <reason>`` of the error to report first: an unknown key (often a typo
    that also explains the other errors), else the first in declaration order."""
    errors = exc.errors(include_url=False)
    err = min(errors, key=lambda e: (e["type"] != "extra_forbidden",
                                     e["type"] == "extra_forbidden" and dotted(e["loc"])))
    key = dotted(err["loc"], prefix)
    text = reason(err, tp)
    return f"{key}: {text}" if key else text
