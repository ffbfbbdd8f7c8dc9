"""Shapes shared by every resource: problems (errors), identifiers, strict JSON values.

Free-form JSON (a trial's ``params``, a student's ``metadata``, teacher and
estimator ``params``) is bounded on the way in (``JsonLimits``: depth, members,
bytes; checked while the request is validated, so before anything is written)
and guarded on the way out (``Shown``: a value stored before those limits that
an answer cannot carry comes back as its JSON text instead of failing the answer).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Annotated, Any

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    SerializerFunctionWrapHandler,
    Strict,
    StringConstraints,
    ValidationError,
    ValidatorFunctionWrapHandler,
    WrapSerializer,
    WrapValidator,
)
from pydantic_core import PydanticCustomError, PydanticSerializationError, to_json

ID_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._:@~+=-]{0,127}$"
ID_DESCRIPTION = "1-128 characters: letters, digits and . _ : @ ~ + = - (starting with a letter or digit)"
_CONTROL = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]")


def _printable(value: str) -> str:
    if _CONTROL.search(value):
        raise ValueError("control characters are not allowed")
    return value


#: What a refused time is told to send instead.
TIME_FORMATS = ("ISO 8601 with a zone: 2026-12-16T14:03:12Z (UTC) or 2026-12-16T14:03:12.250+01:00; MATLAB: "
                "string(datetime('now', 'TimeZone', 'local'), 'yyyy-MM-dd''T''HH:mm:ss.SSSXXX')")


def _parsed_time(value: Any, handler: ValidatorFunctionWrapHandler) -> datetime:
    """A time as pydantic reads it; a text it cannot read is told the formats it can (MATLAB ``datestr``'s
    ``16-Dec-2026 14:03:12`` included), not pydantic's bare "input is too short"."""
    try:
        if not isinstance(value, (str, datetime)):  # the inner validator is lax (a wrap hands it Python values)
            raise PydanticCustomError("datetime_type", "not text")
        return handler(value)
    except (ValidationError, PydanticCustomError) as exc:
        shown = repr(value) if len(repr(value)) <= 40 else repr(value)[:37] + "..."
        raise PydanticCustomError("datetime_format", "{value} is not a time teachd reads; send {formats}",
                                  {"value": shown, "formats": TIME_FORMATS}) from exc


def _utc(value: datetime) -> datetime:
    """Aware UTC. A time without a zone is refused: a rig's clock (MATLAB's ``datestr``, Python's naive
    ``datetime.now()``) is its lab's local time more often than UTC, and a guess would shift every trial by
    hours without a word."""
    if value.tzinfo is None:
        raise PydanticCustomError("datetime_no_zone", "{value} has no time zone: add one (Z for UTC, or the "
                                  "offset, such as +01:00): {example}",
                                  {"value": value.isoformat(), "example": value.isoformat() + "Z"})
    try:
        return value.astimezone(UTC)
    except OverflowError:
        raise ValueError("the time is outside the representable range once converted to UTC") from None


def strict_json(value: Any) -> Any:
    """Refuse what JSON cannot carry faithfully: NaN and infinities, lone surrogates."""
    if type(value) is str:  # the common case, a text field: only a lone surrogate can fail (said as below)
        try:
            value.encode("utf-8")
            return value
        except UnicodeEncodeError:
            pass
    try:
        _STRICT(value).encode("utf-8")
    except ValueError as exc:
        raise ValueError(f"not strict JSON: {exc}") from None
    return value


_STRICT = json.JSONEncoder(allow_nan=False, ensure_ascii=False).encode  # json.dumps's, built once


@dataclass(frozen=True)
class JsonLimits:
    """What one free-form JSON field may hold (``TEACHD_MAX_JSON_*``). Depth counts the objects and arrays a
    value nests (``{"a": [1]}`` is 2 deep); members, the keys and items of all of them; bytes, its UTF-8 JSON."""

    depth: int = 32
    members: int = 10_000
    bytes: int = 65_536


#: Set once per process by ``create_app`` from the settings: request models are module-level classes, and FastAPI
#: validates a body without a per-app context.
_limits = JsonLimits()


def set_json_limits(limits: JsonLimits) -> None:
    global _limits
    _limits = limits


def json_limits() -> JsonLimits:
    return _limits


def check_json(value: Any, limits: JsonLimits | None = None) -> Any:
    """``value`` if it is within the limits and strict JSON, else a validation error that names the limit.

    The walk is iterative, so a value nested deeper than Python's recursion limit is refused, not a crash, and stops
    once it has counted more members than the limit.
    """
    limits = limits or _limits
    stack: list[tuple[Any, int]] = [(value, 1)]
    members = deepest = 0
    while stack:
        item, depth = stack.pop()
        children = item.values() if isinstance(item, dict) else item if isinstance(item, list) else None
        if children is None:
            continue
        deepest = max(deepest, depth)
        members += len(item)
        if members > limits.members:
            raise PydanticCustomError("json_too_many_members", "more than {limit} keys and items in all; at most "
                                      "{limit} (TEACHD_MAX_JSON_MEMBERS)", {"limit": limits.members})
        stack.extend((child, depth + 1) for child in children)
    if deepest > limits.depth:
        raise PydanticCustomError("json_too_deep", "nested {depth} deep; at most {limit} levels "
                                  "(TEACHD_MAX_JSON_DEPTH)", {"depth": deepest, "limit": limits.depth})
    try:
        size = len(json.dumps(value, allow_nan=False, ensure_ascii=False, separators=(",", ":")).encode("utf-8"))
    except ValueError as exc:
        raise ValueError(f"not strict JSON: {exc}") from None
    if size > limits.bytes:
        raise PydanticCustomError("json_too_large", "{size} bytes as JSON; at most {limit} (TEACHD_MAX_JSON_BYTES)",
                                  {"size": size, "limit": limits.bytes})
    return value


def json_path_at(doc: bytes, offset: int) -> list[str | int]:
    """The keys and indexes leading to the value open at byte ``offset`` of the JSON text ``doc`` (read up to
    there): where a parser that gave up at ``offset`` was (``["trials", 3, "params", "a", 0]``)."""
    stack: list[list[Any]] = []  # per open container: [is an array, its key or index, a key is expected next]
    i = 0
    while i < min(offset, len(doc)):
        c = doc[i]
        if c == 0x22:  # a string: skipped whole (with its escapes); in an object where a key is due, the key
            j = i + 1
            while j < len(doc) and doc[j] != 0x22:
                j += 2 if doc[j] == 0x5C else 1
            if stack and stack[-1][2]:
                stack[-1][1:] = [doc[i + 1:j].decode("utf-8", "replace"), False]
            i = j + 1
            continue
        if c in b"{[":
            stack.append([c == 0x5B, 0 if c == 0x5B else None, c == 0x7B])
        elif c in b"}]" and stack:
            stack.pop()
        elif c == 0x2C and stack:  # a comma: the next item, or the next key
            if stack[-1][0]:
                stack[-1][1] += 1
            else:
                stack[-1][2] = True
        i += 1
    return [frame[1] for frame in stack if frame[1] is not None]


def unshown(value: Any) -> dict[str, Any]:
    """What an answer carries in place of a stored free-form value that it cannot carry as it is (nested deeper
    than the serialiser goes, a lone surrogate, a NaN: stored before ``check_json`` bounded such fields): its JSON
    text, so reading what is stored never fails on what is stored."""
    try:
        text: str | None = json.dumps(value)  # ASCII: escapes what UTF-8 cannot carry
    except (ValueError, RecursionError):
        text = None
    return {"$unshown": "stored before teachd bounded free-form JSON: its JSON text is under json", "json": text}


def _shown(value: Any, handler: SerializerFunctionWrapHandler) -> Any:
    try:
        to_json(value)  # a lone surrogate fails only here, at the end of the answer
        return handler(value)  # too deep within the answer fails here
    except PydanticSerializationError:
        return unshown(value)


ClientId = Annotated[str, StringConstraints(pattern=ID_PATTERN), Field(description=ID_DESCRIPTION)]
#: What ``_printable`` and ``strict_json`` refuse in text (control characters, lone surrogates), as a JSON Schema
#: pattern: the document is as strict as the server.
TEXT_PATTERN = "^[^\\x00-\\x08\\x0b\\x0c\\x0e-\\x1f\\x7f\\ud800-\\udfff]*$"
Text = Annotated[str, AfterValidator(_printable), AfterValidator(strict_json),
                 Field(json_schema_extra={"pattern": TEXT_PATTERN})]
#: A time with its zone, as UTC (``_utc``: one without a zone is refused).
UtcDatetime = Annotated[datetime, Strict(False), WrapValidator(_parsed_time), AfterValidator(_utc)]
#: Free-form JSON in a request: strict JSON within ``JsonLimits``.
JsonObject = Annotated[dict[str, Any], AfterValidator(check_json)]
#: Free-form JSON in an answer, as stored (or ``unshown``).
Shown = Annotated[dict[str, Any], WrapSerializer(_shown, return_type=dict[str, Any], when_used="json")]


#: The rule "level, difficulty or both" of trials and overrides, in JSON Schema (the models' validators say it
#: in Python): one of them present and not null.
#: (The level's bounds are repeated: schemathesis's coverage phase reads a branch without the property's own.)
MAX_GRID_LEVEL = 100_000
LEVEL_OR_DIFFICULTY: dict[str, Any] = {"anyOf": [
    {"required": ["level"], "properties": {"level": {"type": "integer", "minimum": 1, "maximum": MAX_GRID_LEVEL}}},
    {"required": ["difficulty"], "properties": {"difficulty": {"type": "number"}}}]}


class Problem(BaseModel):
    """An error, as RFC 9457 problem details (``application/problem+json``)."""

    model_config = ConfigDict(extra="allow")

    type: str = Field(..., description="a URI reference naming the kind of problem: /problems/<code>")
    title: str = Field(..., description="the kind of problem in words")
    status: int = Field(..., description="the HTTP status")
    detail: str = Field(..., description="what was wrong in this request and what to do")
    code: str = Field(..., description="stable slug of the problem, for programs")
    instance: str | None = Field(None, description="the request path")
    errors: list[dict[str, Any]] | None = Field(None, description="validation errors: loc, msg, type")
