"""Value types of the configuration schema: YAML values checked the way a person writes them.

Each type is a pydantic ``Annotated`` type whose checks raise ready-worded errors (``expected a
number, got 'fast'``); ranges are pydantic ``ge``/``le`` constraints, so they appear in the
JSON Schema, and :mod:`.errors` words their violations (``is below the minimum 0.001``).

* :func:`Number` -- a finite real; a string that parses as one is accepted (YAML 1.1 reads
  ``1.0e7``, without an exponent sign, as a string). ``true``/``false`` are not numbers.
* :func:`Whole` -- a whole number (``3`` or ``3.0``), returned as ``int``.
* :data:`Flag` -- ``true`` or ``false`` only (not ``1``, not ``"yes"``).
* :data:`Text` -- a non-empty string; :func:`Choice` -- one of a tuple of strings;
  :data:`PathText` -- a path, made absolute against ``context["base_dir"]`` when given;
  :data:`NodeName` -- a ROS 2 node name, relative or fully qualified.
* :class:`Section` -- a mapping of declared keys only; a key set to ``null`` takes its default.
* :func:`Key` -- a key's default and description (``Field`` with the description second).

Values echoed in messages go through :func:`echo`: a repr of at most :data:`MAX_ECHO`
characters, so no input makes a long message.
"""

import functools
import math
import os
import re
import reprlib
from typing import Annotated, Any, Literal, Union, get_args, get_origin

import annotated_types
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    TypeAdapter,
    ValidationError,
    ValidationInfo,
    model_validator,
)
from pydantic_core import PydanticCustomError

#: At most this many characters of an input value are echoed in a message (:func:`echo`).
MAX_ECHO = 100

_REPR = reprlib.Repr()  # keyword arguments only from Python 3.12
_REPR.maxlevel, _REPR.maxstring, _REPR.maxother = 3, MAX_ECHO, MAX_ECHO
_REPR.maxtuple = _REPR.maxlist = _REPR.maxdict = _REPR.maxset = _REPR.maxfrozenset = 4


def clip(text: str, limit: int = MAX_ECHO) -> str:
    """``text`` cut to ``limit`` characters, ending in ``...`` when cut."""
    return text if len(text) <= limit else text[:limit - 3] + "..."


def echo(value, limit: int = MAX_ECHO) -> str:
    """The repr of an input value for a message: at most ``limit`` characters (``...``)."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 128:
        if value.bit_length() > 13000:  # over 3900 digits: str() would refuse it
            return f"{'-' if value < 0 else ''}<a whole number of about " \
                   f"{int(value.bit_length() * math.log10(2)) + 1} digits>"
        text = str(value)
        return f"{text[:20]}... ({len(text.lstrip('-'))} digits)"
    return clip(_REPR.repr(value), limit)


def _fail(kind: str, message: str, **ctx):
    # ctx values are already words: the template only substitutes them.
    raise PydanticCustomError(kind, message, {k: str(v) for k, v in ctx.items()})


def _g(x) -> str:
    return str(x) if isinstance(x, int) else f"{x:g}"


def _to_number(value, whole: bool = False, ge=None, le=None):
    if isinstance(value, str):  # YAML 1.1 reads 1.0e7 (no exponent sign) as a string
        try:
            value = float(value)
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _fail("number_expected", "expected a number, got {got}", got=echo(value))
    if isinstance(value, float):
        if whole and not value.is_integer():
            _fail("whole_number_expected", "expected a whole number, got {got}", got=echo(value))
        if not math.isfinite(value):
            _fail("finite_number_expected", "{got} is not a finite number", got=echo(value))
    elif not whole and abs(value) > 1e308:   # no float holds it: out of any float range
        if value > 0 and le is not None:
            _fail("number_too_large", "{got} is above the maximum {le}", got=echo(value), le=_g(le))
        if value < 0 and ge is not None:
            _fail("number_too_small", "{got} is below the minimum {ge}", got=echo(value), ge=_g(ge))
        _fail("finite_number_expected", "{got} is not a finite number", got=echo(value))
    return value  # pydantic casts it (2 -> 2.0, 3.0 -> 3); range errors show it as written


def _to_whole(value):
    return _to_number(value, whole=True)


def _to_flag(value):
    if not isinstance(value, bool):
        _fail("bool_expected", "expected true or false, got {got}", got=echo(value))
    return value


def _to_text(value):
    if not isinstance(value, str) or not value:
        _fail("text_expected", "expected a non-empty string, got {got}", got=echo(value))
    return value


def _resolve(value: str, info: ValidationInfo) -> str:
    base = (info.context or {}).get("base_dir")
    if base is None or os.path.isabs(value):
        return value
    return os.path.normpath(os.path.join(base, value))


def Number(ge: float | None = None, le: float | None = None):
    """A finite real number in ``ge..le`` (either bound may be None)."""
    # The converter last: it runs first, so a range error shows the value it returns.
    def convert(value):
        return _to_number(value, ge=ge, le=le)
    return Annotated[float, Field(ge=ge, le=le), BeforeValidator(convert)]


def Whole(ge: int | None = None, le: int | None = None):
    """A whole number in ``ge..le``, as ``int``."""
    return Annotated[int, Field(ge=ge, le=le), BeforeValidator(_to_whole)]


def Choice(choices: tuple[str, ...]):
    """One of ``choices`` (a tuple of strings, defined where the names live)."""
    def check(value):
        _to_text(value)
        if value not in choices:
            _fail("choice", "{got} is not one of {choices}", got=echo(value),
                  choices=", ".join(choices))
        return value
    return Annotated[Literal[tuple(choices)], BeforeValidator(check)]


def Key(default, description: str, **kw):
    """A key's default (``...``: required) and description (its unit last, in brackets)."""
    return Field(default, description=description, **kw)


#: A ROS 2 node name: relative (``ephemeris``) or fully qualified (``/bs1/ephemeris``).
NODE_NAME_PATTERN = r"^/?([A-Za-z_][A-Za-z0-9_]*/)*[A-Za-z_][A-Za-z0-9_]*$"
_NODE_NAME = re.compile(NODE_NAME_PATTERN)


def _to_node_name(value):
    _to_text(value)
    if len(value) > 255 or not _NODE_NAME.match(value):
        _fail("node_name", "{got} is not a ROS node name (letters, digits and _, parts "
              "joined by /)", got=echo(value))
    return value


Flag = Annotated[bool, BeforeValidator(_to_flag)]
Text = Annotated[str, BeforeValidator(_to_text)]
NodeName = Annotated[str, BeforeValidator(_to_node_name)]
PathText = Annotated[str, BeforeValidator(_to_text), AfterValidator(_resolve)]


class Section(BaseModel):
    """A mapping with declared keys only; ``null`` (or an empty section) means the defaults."""

    model_config = ConfigDict(extra="forbid")

    @model_validator(mode="before")
    @classmethod
    def _mapping(cls, data: Any):
        if data is None:
            return {}
        if isinstance(data, BaseModel):
            return data
        if not isinstance(data, dict):
            _fail("mapping_expected", "expected a mapping, got {got}", got=type(data).__name__)
        return {k: v for k, v in data.items() if v is not None}


# --- reading the schema back (ranges, choices, item types) for messages and documentation.

def unwrap(tp):
    """``(type, metadata)``: ``tp`` without ``Annotated`` and ``Optional`` around it."""
    meta = []
    while True:
        if get_origin(tp) is Annotated:
            meta += list(tp.__metadata__)
            tp = get_args(tp)[0]
        elif get_origin(tp) is Union and type(None) in get_args(tp):
            rest = [a for a in get_args(tp) if a is not type(None)]
            tp = rest[0] if len(rest) == 1 else Union[tuple(rest)]
        else:
            return tp, meta


def _flat(meta):
    for m in meta:
        if hasattr(m, "metadata") and not isinstance(m, annotated_types.BaseMetadata):
            yield from _flat(m.metadata)  # a FieldInfo inside Annotated
        else:
            yield m


def value_range(tp, metadata=()) -> tuple[float | None, float | None]:
    """The ``(min, max)`` of a value type (or of a list's items), None where unbounded."""
    tp, meta = unwrap(tp)
    if get_origin(tp) is list:
        return value_range(get_args(tp)[0])
    lo = hi = None
    for m in _flat(list(metadata) + meta):
        if isinstance(m, annotated_types.Ge):
            lo = m.ge
        elif isinstance(m, annotated_types.Le):
            hi = m.le
    return lo, hi


def choices_of(tp) -> tuple | None:
    """The choices of a :func:`Choice` type (or of a list's items), else None."""
    tp, _ = unwrap(tp)
    if get_origin(tp) is list:
        return choices_of(get_args(tp)[0])
    return get_args(tp) if get_origin(tp) is Literal else None


def is_path(tp, metadata=()) -> bool:
    """True for a :data:`PathText` (resolved against the config file's directory)."""
    _, meta = unwrap(tp)
    return any(isinstance(m, AfterValidator) and m.func is _resolve
               for m in _flat(list(metadata) + meta))


def field_range(model: type[BaseModel], name: str) -> tuple[float | None, float | None]:
    """The ``(min, max)`` declared for ``model``'s field ``name``."""
    f = model.model_fields[name]
    return value_range(f.annotation, f.metadata)


def item_model(tp) -> type[BaseModel] | None:
    """The model of a section type, or of the items of a list of sections, else None."""
    tp, _ = unwrap(tp)
    if get_origin(tp) is list:
        tp, _ = unwrap(get_args(tp)[0])
    return tp if isinstance(tp, type) and issubclass(tp, BaseModel) else None


# --- wording a refusal, and checking one value as a schema field.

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


@functools.lru_cache(maxsize=None)
def field_adapter(model: type[BaseModel], name: str) -> tuple[TypeAdapter, Any]:
    """``(TypeAdapter, type)`` of ``model``'s field ``name``, its constraints included."""
    f = model.model_fields[name]
    tp = Annotated[(f.annotation, *f.metadata)] if f.metadata else f.annotation
    return TypeAdapter(tp), tp


def check_field(model: type[BaseModel], name: str, value, label: str | None = None):
    """``value`` checked as ``model``'s field ``name`` is in a file (its type, range and
    choices: the schema's own) and returned as the schema reads it; ValueError worded like a
    file's error, naming ``label`` (default ``name``): ``wavelength_m: 0.0 is below the minimum
    1e-07``."""
    adapter, tp = field_adapter(model, name)
    try:
        return adapter.validate_python(value)
    except ValidationError as e:
        raise ValueError(f"{label or name}: {reason(e.errors(include_url=False)[0], tp)}") \
            from None
