"""What a JSON request body must be beyond its shape, checked once for every ``/v1`` route (``BodyLimit``):

* **UTF-8.** JSON is UTF-8 (RFC 8259 §8.1) and that is how every body is read: a ``Content-Type`` that names
  another ``charset`` (``latin-1``, ``utf-16``, ...) is refused (415) rather than read as what it is not.
* **Each key once per object.** ``{"trial_id": "a", "trial_id": "b"}`` has no one meaning (RFC 8259 §4: the
  names "SHOULD be unique"); parsers differ on which one wins, so the sender's and teachd's reading of it could
  differ. It is refused (422, naming the key and where it is), on every route, before any route reads the body.

The duplicate check is the standard library's C parser with a hook per object (a few microseconds for a trial
post); a body it cannot parse is left to the route, whose parser says what is wrong with it.
"""

from __future__ import annotations

import json
from typing import Any

_UTF8 = (b"utf-8", b"utf8")


def foreign_charset(media: bytes) -> str | None:
    """The ``charset`` a JSON ``Content-Type`` names when it is not UTF-8; None when it names none or UTF-8."""
    if b";" not in media:
        return None
    for parameter in media.split(b";")[1:]:
        name, _, value = parameter.partition(b"=")
        if name.strip().lower() == b"charset":
            charset = value.strip().strip(b'"').strip().lower()
            if charset not in _UTF8:
                return charset.decode("latin-1")[:40]
    return None


class _Duplicate(Exception):
    def __init__(self, key: str):
        self.key = key


def _unique(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    found = dict(pairs)
    if len(found) != len(pairs):
        raise _Duplicate(next(k for i, (k, _) in enumerate(pairs) if any(k == o for o, _ in pairs[:i])))
    return found


def duplicate_key(body: bytes) -> tuple[list[str], str] | None:
    """Where the first object with a key twice is (the path of keys and indices down to that key) and the key;
    None when every object's keys are distinct, or the body is no JSON the route would take either."""
    try:
        json.loads(body, object_pairs_hook=_unique)
    except _Duplicate:
        pass
    except (ValueError, RecursionError):
        return None
    else:
        return None
    return _locate(json.loads(body, object_pairs_hook=_Marked.of))


class _Marked(dict):
    """An object of the body, parsed again on the refusal path: ``duplicate`` is the key it has twice, if any."""

    duplicate: str | None = None

    @classmethod
    def of(cls, pairs: list[tuple[str, Any]]) -> _Marked:
        marked = cls(pairs)
        if len(marked) != len(pairs):
            try:
                _unique(pairs)
            except _Duplicate as exc:
                marked.duplicate = exc.key
        return marked


def _locate(value: Any, path: tuple[str, ...] = ()) -> tuple[list[str], str] | None:
    """The path to the first object with a key twice, walking from the top: an object before the values it
    holds, its members and a list's items in order."""
    if isinstance(value, _Marked):
        if value.duplicate is not None:
            return [*path, value.duplicate], value.duplicate
        for key, inner in value.items():
            found = _locate(inner, (*path, key))
            if found is not None:
                return found
    elif isinstance(value, list):
        for i, inner in enumerate(value):
            found = _locate(inner, (*path, str(i)))
            if found is not None:
                return found
    return None
