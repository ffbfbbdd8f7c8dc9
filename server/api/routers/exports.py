"""``?format=jsonl|csv|parquet``: a whole transcript, streamed page by page (each page its own short read,
bounded by count and bytes).

Every row is written whole: a stored value that cannot be written as it is (free-form JSON nested deeper than
the encoder goes, a NaN, stored before teachd bounded such fields) is written as ``unshown`` text instead, so an
export never stops with half a body on a bad row.

CSV is what pandas' ``read_csv`` and MATLAB's ``readtable`` read as it is: a header row, ISO 8601 times, an
empty cell for null, a free-form JSON value (``params``) as one quoted JSON text cell. It is also safe to open in
a spreadsheet: a text cell that starts with ``=``, ``+``, ``-``, ``@``, a tab or a carriage return, which Excel,
LibreOffice and Google Sheets would run as a formula (``=HYPERLINK(...)`` in a session id a rig sent), is written
with a single quote before it (``csv_text``; OWASP's advice), so it shows as the text it is. Only text: a number,
a negative one too, is written as the number it is. Parquet (with pyarrow
installed) writes a row group per page, the same columns typed, JSON values as JSON text.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Callable, Iterator
from dataclasses import fields
from datetime import datetime
from typing import Any, Literal

from fastapi.responses import StreamingResponse

from ..schemas.common import unshown

Format = Literal["json", "jsonl", "csv"]
MEDIA = {"jsonl": "application/x-ndjson", "csv": "text/csv; charset=utf-8",
         "parquet": "application/vnd.apache.parquet"}


def export_content(json_model: type | None, parquet: bool = False) -> dict[str, Any]:
    """The 200 response's content in the OpenAPI document: JSON page, JSON lines, CSV (or Parquet)."""
    content: dict[str, Any] = {}
    if json_model is not None:
        content["application/json"] = {"schema": {"$ref": f"#/components/schemas/{json_model.__name__}"}}
    content["application/x-ndjson"] = {"schema": {"type": "string"}, "description": "one JSON object per line"}
    content["text/csv"] = {"schema": {"type": "string"}, "description": "a header row, then one row each"}
    if parquet:
        content[MEDIA["parquet"]] = {"schema": {"type": "string", "format": "binary"},
                                     "description": "Parquet, a row group per page (needs pyarrow on the server)"}
    return content


def stream(pages: Iterator[list], record_type: type, fmt: str, filename: str,
           columns: list[str] | None = None) -> StreamingResponse:
    """The rows of ``pages`` (records of ``record_type``) as ``fmt``: ``columns`` of its fields, or all."""
    names = columns or [f.name for f in fields(record_type)]
    if fmt == "parquet":
        from .parquet import parquet_body
        return _response(parquet_body(pages, record_type, names), fmt, filename)
    encode = _jsonl if fmt == "jsonl" else _csv(names)

    def row(item: Any) -> bytes:
        values = {name: getattr(item, name) for name in names}  # not asdict: it deep-copies, recursively
        try:
            return encode(values)
        except (ValueError, RecursionError):
            return encode({k: _writable(v) for k, v in values.items()})

    def body() -> Iterator[bytes]:
        if fmt == "csv":
            yield _csv_row(names)
        for items in pages:
            yield b"".join(row(item) for item in items)

    return _response(body(), fmt, filename)


def _response(body: Iterator[bytes], fmt: str, filename: str) -> StreamingResponse:
    return StreamingResponse(body, media_type=MEDIA[fmt],
                             headers={"Content-Disposition": f'attachment; filename="{filename}.{fmt}"'})


def _writable(value: Any) -> Any:
    """A stored value that could not be written, as it can be."""
    if isinstance(value, (dict, list)):
        return unshown(value)
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _plain(value: Any) -> Any:
    return value.isoformat() if isinstance(value, datetime) else value


def _jsonl(row: dict[str, Any]) -> bytes:
    return (json.dumps({k: _plain(v) for k, v in row.items()}, separators=(",", ":"), allow_nan=False) + "\n"
            ).encode()


#: What makes a spreadsheet read a cell as a formula (or, a tab or a carriage return first, lets one hide).
FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")


def csv_text(value: Any) -> Any:
    """A CSV cell's value, spreadsheet-safe: text a spreadsheet would take for a formula gets a ``'`` before it;
    anything else (numbers, negative ones too) is left as it is."""
    return "'" + value if isinstance(value, str) and value.startswith(FORMULA_STARTS) else value


def _csv(names: list[str]) -> Callable[[dict[str, Any]], bytes]:
    def encode(row: dict[str, Any]) -> bytes:
        cells = []
        for name in names:
            v = row[name]
            cells.append(json.dumps(v, separators=(",", ":"), allow_nan=False) if isinstance(v, (dict, list)) else
                         "" if v is None else csv_text(_plain(v)))
        return _csv_row(cells)
    return encode


def _csv_row(cells: list[Any]) -> bytes:
    """One row, ended by ``\n``. Written with a ``\r\n`` terminator, then given ``\n``: the writer quotes a cell
    that holds a character of its terminator, so a carriage return in a cell stays inside its quotes (with ``\n``
    alone, Python's writer leaves it bare, and readers take it for the end of the row)."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\r\n").writerow(cells)
    return (buf.getvalue()[:-2] + "\n").encode()
