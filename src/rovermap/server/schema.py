"""The one schema layer: every request body and path/query number is checked here.

Bodies are decoded with msgspec straight into typed, frozen structs: exact JSON types (``"4"`` is
not an integer, ``true`` is not a number, ``2.0`` is not an integer), finite numbers in their
ranges, integers within SQLite's 64-bit range, names without control characters, no unknown
fields, and a bounded nesting depth checked on the raw bytes *before* any parser sees them.
msgspec was chosen over pydantic because it is strict by default (pydantic's default "lax" mode
turns ``"4"`` into 4), decodes and validates in one C pass, and emits JSON Schema for the
OpenAPI document (:func:`openapi`).

A failure raises :class:`rovermap.errors.InputError` (HTTP 400) naming the field.
"""

from __future__ import annotations

import re
from typing import Annotated, Any, Literal, TypeVar

import msgspec

from ..errors import InputError

INT64_MAX = 2**63 - 1
MAX_DEPTH = 16
"""Deepest nesting of ``[`` / ``{`` accepted in a body (ours need 2)."""

Index = Annotated[int, msgspec.Meta(ge=0, le=INT64_MAX)]
Version = Annotated[int, msgspec.Meta(ge=0, le=INT64_MAX)]
Coordinate = Annotated[float, msgspec.Meta(ge=-1e8, le=1e8)]
"""Site-frame metres: within 100,000 km of the site origin (also rejects inf; JSON has no NaN)."""
Heading = Annotated[float, msgspec.Meta(ge=-360.0, le=720.0)]
Position = Annotated[int, msgspec.Meta(ge=-(2**31), le=2**31 - 1)]
Opacity = Annotated[float, msgspec.Meta(ge=0.0, le=1.0)]
Name = Annotated[str, msgspec.Meta(min_length=1, max_length=64,
                                   pattern=r"^[^\x00-\x1f\x7f-\x9f]+$")]
Password = Annotated[str, msgspec.Meta(min_length=1, max_length=1024)]


class Body(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Base of every request body."""


class Edit(Body, frozen=True):
    """An undo or redo; the base of every edit.  ``user`` is accepted for old clients and
    ignored: the author is the authenticated account."""

    base_version: Version
    user: str | None = None


class MoveBody(Body, frozen=True):
    base_version: Version
    point: Index
    x: Coordinate
    y: Coordinate
    heading_deg: Heading | msgspec.UnsetType | None = msgspec.UNSET
    """Omitted: the heading the location's anchor has (``corrections.append`` ``keep_heading``);
    null: none (the mosaic drawn at the reported heading)."""
    user: str | None = None


class ResetBody(Body, frozen=True):
    base_version: Version
    point: Index
    user: str | None = None


class RestoreBody(Body, frozen=True):
    base_version: Version
    version: Version
    user: str | None = None


class LayerPatch(Body, frozen=True):
    visible: bool | None = None
    opacity: Opacity | None = None
    position: Position | None = None


class MosaicOrder(Body, frozen=True):
    where: Literal["front", "back"]


class Login(Body, frozen=True):
    name: Name
    password: Password


class Empty(Body, frozen=True):
    """A body with nothing in it (``{}``), e.g. logout."""


T = TypeVar("T", bound=Body)
_DECODERS: dict[type[Body], msgspec.json.Decoder[Any]] = {}
_BRACKETS = re.compile(rb'"(?:[^"\\]|\\.)*"|[\[\]{}]')


def depth(raw: bytes) -> int:
    """The deepest nesting of arrays and objects in the JSON text ``raw`` (strings skipped).

    Examples
    --------
    >>> depth(b'{"a": [1, {"b": "[[["}]}')
    3
    """
    d = top = 0
    for m in _BRACKETS.finditer(raw):
        c = m.group()
        if c in (b"[", b"{"):
            d += 1
            top = max(top, d)
        elif c in (b"]", b"}"):
            d -= 1
    return top


def decode(raw: bytes, cls: type[T]) -> T:
    """``raw`` as a ``cls``, or :class:`InputError` saying what is wrong and where.

    Examples
    --------
    >>> decode(b'{"point": 4, "x": 1, "y": 2.5, "base_version": 0}', MoveBody).x
    1.0
    >>> decode(b'{"point": "4", "x": 1, "y": 2, "base_version": 0}', MoveBody)
    Traceback (most recent call last):
    ...
    rovermap.errors.InputError: invalid request body: Expected `int`, got `str` - at `$.point`
    """
    if raw.count(b"[") + raw.count(b"{") > MAX_DEPTH and depth(raw) > MAX_DEPTH:
        raise InputError(f"request body nested deeper than {MAX_DEPTH} levels")
    dec = _DECODERS.get(cls)
    if dec is None:
        dec = _DECODERS[cls] = msgspec.json.Decoder(cls)
    try:
        body: T = dec.decode(raw or b"{}")
    except msgspec.ValidationError as exc:
        raise InputError(f"invalid request body: {exc}") from None
    except msgspec.DecodeError as exc:
        raise InputError(f"malformed JSON body: {exc}") from None
    return body


def path_int(raw: str, name: str) -> int:
    """A non-negative integer path or query parameter within SQLite's range."""
    if not raw.isascii() or not raw.isdigit() or len(raw) > 19 or int(raw) > INT64_MAX:
        raise InputError(f"{name} must be a non-negative integer, got {raw[:40]!r}")
    return int(raw)


def query_int(raw: str | None, name: str) -> int:
    """An integer query parameter (optionally negative) within SQLite's range."""
    if raw is None:
        raise InputError(f"query parameter {name} is required")
    neg = raw.startswith("-")
    v = path_int(raw[1:] if neg else raw, f"query parameter {name}")
    return -v if neg else v


def query_bool(raw: str | None, name: str, default: bool = False) -> bool:
    """A flag query parameter: ``1``/``true``/``yes`` or ``0``/``false``/``no`` (absent: default).

    >>> query_bool("yes", "original"), query_bool(None, "original")
    (True, False)
    """
    if raw is None:
        return default
    v = raw.strip().lower()
    if v in ("1", "true", "yes"):
        return True
    if v in ("0", "false", "no", ""):
        return False
    raise InputError(f"query parameter {name} must be 1/true/yes or 0/false/no, got {raw!r}")


def openapi() -> dict[str, Any]:
    """The request bodies as an OpenAPI 3.1 components section (JSON Schema from msgspec)."""
    (schemas, components) = msgspec.json.schema_components(
        [MoveBody, ResetBody, RestoreBody, Edit, LayerPatch, MosaicOrder, Login],
        ref_template="#/components/schemas/{name}")
    return {"openapi": "3.1.0", "info": {"title": "rovermap", "version": "1"},
            "components": {"schemas": components},
            "x-bodies": {s["$ref"].rsplit("/", 1)[1]: s for s in schemas}}
