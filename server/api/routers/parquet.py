"""``?format=parquet``: an export as Parquet, streamed a row group per page (pyarrow, imported only here).

Parquet puts its index at the end of the file, but each row group is whole when written: the writer's sink is
drained after every page, so an export holds one page in memory, as the text formats do.
"""

from __future__ import annotations

import json
import typing
from collections.abc import Iterator
from datetime import datetime
from types import ModuleType, UnionType
from typing import Any

from ..problems import ProblemError
from ..schemas.common import unshown


def require_pyarrow() -> ModuleType:
    """pyarrow, or a 422 that says how to get it (checked before an export starts, never halfway)."""
    try:
        import pyarrow
        import pyarrow.parquet  # the writer lives in the submodule
    except ImportError:
        raise ProblemError(422, "format-unavailable", "format=parquet needs pyarrow installed on the server "
                           "(pip install pyarrow, or teachd[parquet]); format=csv or jsonl need nothing") from None
    return pyarrow


def parquet_body(pages: Iterator[list], record_type: type, names: list[str]) -> Iterator[bytes]:
    pa = require_pyarrow()
    import pyarrow.parquet as pq

    hints = typing.get_type_hints(record_type)
    schema = pa.schema([(name, _arrow_type(pa, hints[name])) for name in names])
    json_columns = [name for name in names if _base(hints[name]) in (dict, list)]

    class Sink:
        """A write-only file whose bytes are handed on as soon as they are written."""

        def __init__(self) -> None:
            self.chunks: list[bytes] = []
            self.closed = False

        def write(self, data: Any) -> int:
            self.chunks.append(bytes(data))
            return len(data)

        def flush(self) -> None:
            pass

        def drain(self) -> bytes:
            out, self.chunks = b"".join(self.chunks), []
            return out

    sink = Sink()
    writer = pq.ParquetWriter(pa.PythonFile(sink, mode="w"), schema)
    try:
        for items in pages:
            columns = {name: [getattr(item, name) for item in items] for name in names}
            for name in json_columns:
                columns[name] = [None if v is None else _json_text(v) for v in columns[name]]
            writer.write_table(pa.table(columns, schema=schema))
            yield sink.drain()
    finally:
        writer.close()
    yield sink.drain()


def _json_text(value: Any) -> str:
    try:
        return json.dumps(value, separators=(",", ":"), allow_nan=False)
    except (ValueError, RecursionError):
        return json.dumps(unshown(value), separators=(",", ":"))


def _base(hint: Any) -> Any:
    """``X | None`` -> X; a generic alias -> its origin (``dict[str, Any]`` -> dict)."""
    if isinstance(hint, UnionType) or typing.get_origin(hint) is typing.Union:
        hint = next(a for a in typing.get_args(hint) if a is not type(None))
    return typing.get_origin(hint) or hint


def _arrow_type(pa: ModuleType, hint: Any) -> Any:
    base = _base(hint)
    if base is datetime:
        return pa.timestamp("us", tz="UTC")
    return {bool: pa.bool_(), int: pa.int64(), float: pa.float64(), str: pa.string()}.get(base, pa.string())
