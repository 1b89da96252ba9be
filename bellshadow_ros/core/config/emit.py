"""The schema, printed: the default configuration as commented YAML, and the JSON Schema.

``bellshadow config --defaults`` prints :func:`defaults_yaml` (it loads back to the defaults);
``bellshadow config --json-schema`` prints :func:`json_schema_text`, committed as
``config/bellshadow.schema.json`` for editors (``# yaml-language-server: $schema=...``).
"""

from __future__ import annotations

import json
import textwrap
from typing import Literal, get_args, get_origin

import yaml
from pydantic import BaseModel

from ..fields import is_path, item_model, unwrap, value_range
from .schema import Config

_WIDTH = 99
_HEADER = """\
bellshadow configuration: every key with its default (`bellshadow config --defaults`).
Each key's comment gives its description, [unit], kind and range. Keys left out (or null) take
these defaults; unknown keys, wrong kinds and out-of-range values are refused at start-up.
Editors check a config against config/bellshadow.schema.json given the comment line
"# yaml-language-server: $schema=<path from the YAML file to>/bellshadow.schema.json"."""


def _bound(x) -> str:
    return str(x) if isinstance(x, int) else f"{x:g}"


def _kind(tp, metadata=(), plural: bool = False) -> str:
    """``whole number in 2..100000``, ``one of secz, kasten_young``, ``list of text``..."""
    base, _ = unwrap(tp)
    nullable = ", or null" if type(None) in get_args(tp) else ""
    if get_origin(base) is Literal:
        return ("each " if plural else "") + "one of " + ", ".join(get_args(base))
    if get_origin(base) is list:
        return "list of " + _kind(get_args(base)[0], plural=True) + nullable
    if item_model(base) is not None:
        return "mappings" if plural else "mapping"
    if base is bool:
        return "true or false"
    if base is str:
        word = ("paths" if plural else "path") if is_path(tp, metadata) else "text"
        return word + nullable
    word = ("whole numbers" if plural else "whole number") if base is int else (
        "numbers" if plural else "number")
    lo, hi = value_range(tp, metadata)
    if lo is not None and hi is not None:
        word += f" in {_bound(lo)}..{_bound(hi)}"
    elif lo is not None:
        word += f" >= {_bound(lo)}"
    elif hi is not None:
        word += f" <= {_bound(hi)}"
    return word + nullable


def _comment(field, indent: str, section: bool = False) -> list[str]:
    parts = [field.description.rstrip(".")]
    if not section:
        parts.append(_kind(field.annotation, field.metadata))
    if field.is_required():
        parts.append("required")
    return textwrap.wrap("; ".join(parts), _WIDTH - len(indent) - 2,
                         initial_indent=f"{indent}# ", subsequent_indent=f"{indent}# ",
                         break_on_hyphens=False)


def _scalar(value) -> str:
    text = yaml.safe_dump(value, default_flow_style=True, width=10**9).strip()
    return text[:-3].rstrip() if text.endswith("\n...") else text


def _default(field):
    if field.is_required():
        return field.examples[0]
    return field.get_default(call_default_factory=True)


def _lines(model: type[BaseModel], indent: str = "", top: bool = False) -> list[str]:
    out = []
    for name, field in model.model_fields.items():
        if top and out:
            out.append("")
        section = item_model(field.annotation)
        base, _ = unwrap(field.annotation)
        nested = section is not None and get_origin(base) is not list
        out += _comment(field, indent, section=nested)
        if nested:
            out.append(f"{indent}{name}:")
            out += _lines(section, indent + "  ")
            continue
        out.append(f"{indent}{name}: {_scalar(_default(field))}")
        if section is not None:  # a list of mappings: one, commented out, as an example
            item = _lines(section, "  ")
            item[0] = "- " + item[0][2:]
            out.append(f"{indent}# for example:")
            out += [f"{indent}# {line}" for line in item]
    return out


def defaults_yaml() -> str:
    """The whole default configuration as YAML, a comment above every key."""
    head = [f"# {line}" if line else "#" for line in _HEADER.splitlines()]
    return "\n".join(head + [""] + _lines(Config, top=True)) + "\n"


def _drop_titles(node):
    if isinstance(node, dict):
        return {k: _drop_titles(v) for k, v in node.items()
                if not (k == "title" and isinstance(v, str))}
    if isinstance(node, list):
        return [_drop_titles(v) for v in node]
    return node


def json_schema() -> dict:
    """The JSON Schema of a configuration file (pydantic's, without generated titles)."""
    schema = _drop_titles(Config.model_json_schema())
    return {"title": "bellshadow configuration", **schema}


def json_schema_text() -> str:
    """:func:`json_schema` as the text of ``config/bellshadow.schema.json``."""
    return json.dumps(json_schema(), indent=2) + "\n"
