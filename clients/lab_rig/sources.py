"""Where trial records come from: a file (read once or followed as it grows) or stdin; JSON lines or CSV.

A source yields ``Item``s: the line number, the record (a dict) or the
``RecordError`` that line earned, and the byte offset just past the line. The
caller stores that offset with the record in the same transaction (the spool),
so a restarted client resumes exactly where the stored records end: nothing
skipped, nothing read twice that matters (a record read twice has the same
trial id and is one trial).

* Only complete lines are records while following: a line still being written
  (no newline yet) waits for the next poll. A file read once also takes a last
  line without a newline.
* A followed file that shrinks or is replaced (another inode: log rotation, a
  new session file under the same name) is read again from its start, with a
  warning; the re-read records deduplicate by trial id.
* CSV: the first line is the header; each later line is one row. Rows with
  newlines inside quoted cells are not supported (rigs write one row a line).
  A cell holding JSON (``{"contrast": 0.5}``) becomes that value.
"""

from __future__ import annotations

import csv
import json
import logging
import os
import queue
import sys
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Literal

from .records import RecordError

log = logging.getLogger(__name__)

Format = Literal["jsonl", "csv", "tsv"]
_READ_CHUNK = 1 << 16


@dataclass(frozen=True)
class Item:
    """One line's worth: ``record`` is the parsed dict, or ``error`` says why the line is no record."""

    number: int  # 1-based line number in the source (the header is line 1 of a CSV)
    offset: int | None  # byte offset just past this line (None for stdin)
    text: str
    record: dict[str, Any] | None = None
    error: RecordError | None = None


def format_for(path: str | None, given: str | None) -> Format:
    """The format named, else the one the file's suffix says (``.csv``, ``.tsv``), else JSON lines."""
    if given:
        if given not in ("jsonl", "csv", "tsv"):
            raise ValueError(f"unknown input format {given!r}: use jsonl, csv or tsv")
        return given  # type: ignore[return-value]
    suffix = Path(path).suffix.lower() if path else ""
    return "csv" if suffix == ".csv" else "tsv" if suffix == ".tsv" else "jsonl"


class LineDecoder:
    """Text lines -> records, in one format. Keeps the CSV header."""

    def __init__(self, fmt: Format, header: list[str] | None = None):
        self.fmt = fmt
        self.header = header

    def decode(self, number: int, text: str, offset: int | None) -> Item | None:
        """The item for one line; None for a blank line or a CSV header."""
        if not text.strip():
            return None
        if self.fmt == "jsonl":
            try:
                value = json.loads(text)
            except ValueError as exc:
                return Item(number, offset, text, error=RecordError(f"line {number} is not JSON: {exc}"))
            if not isinstance(value, dict):
                return Item(number, offset, text, error=RecordError(
                    f"line {number} is JSON {type(value).__name__}, not an object of fields"))
            return Item(number, offset, text, record=value)
        cells = next(csv.reader([text], delimiter="," if self.fmt == "csv" else "\t"))
        if self.header is None:
            self.header = [c.strip() for c in cells]
            return None
        if len(cells) != len(self.header):
            return Item(number, offset, text, error=RecordError(
                f"line {number} has {len(cells)} cells; the header has {len(self.header)}"))
        return Item(number, offset, text, record=dict(zip(self.header, cells, strict=True)))


class FileSource:
    """A file read from a byte offset, once (``follow=False``) or as it grows.

    ``poll()`` returns the items that are complete now, without blocking.
    ``done`` is true once a file read once has been read to its end.
    """

    def __init__(self, path: str | Path, fmt: Format, follow: bool = False, offset: int = 0,
                 inode: int | None = None, line: int = 0):
        self.path = Path(path)
        self.fmt, self.follow = fmt, follow
        self.offset, self.inode, self.line = offset, inode, line
        self.done = False
        self._buf = b""
        self._file: IO[bytes] | None = None
        self.decoder = LineDecoder(fmt)

    @property
    def key(self) -> str:
        """The name under which the spool keeps this source's position."""
        return f"file:{self.path.resolve()}"

    def _open(self) -> bool:
        try:
            st = os.stat(self.path)
        except FileNotFoundError:
            if not self.follow:
                raise
            return False  # not created yet: a followed file may appear later
        if self.inode is not None and (st.st_ino != self.inode or st.st_size < self.offset):
            log.warning("%s was replaced or truncated: reading it again from the start "
                        "(records already sent are recognised by their trial ids)", self.path)
            self.offset, self.line = 0, 0
        self.inode = st.st_ino
        self._file = open(self.path, "rb")  # noqa: SIM115 (kept open while following)
        # Resuming mid-file, the CSV header is the file's first line; from the start, the decoder reads it.
        self.decoder.header = self._header() if self.fmt != "jsonl" and self.offset > 0 else None
        self._file.seek(self.offset)
        self._buf = b""
        return True

    def _header(self) -> list[str] | None:
        with open(self.path, "rb") as f:
            first = f.readline().decode("utf-8", errors="replace").rstrip("\r\n")
        return next(csv.reader([first], delimiter="," if self.fmt == "csv" else "\t"))

    def _rotated(self) -> bool:
        try:
            st = os.stat(self.path)
        except FileNotFoundError:
            return False
        return st.st_ino != self.inode or st.st_size < self.offset + len(self._buf)

    def poll(self) -> list[Item]:
        if self.done:
            return []
        if self._file is None and not self._open():
            return []
        if self.follow and self._rotated():
            self.close()
            self._open()
        assert self._file is not None
        items: list[Item] = []
        while True:
            chunk = self._file.read(_READ_CHUNK)
            if not chunk:
                break
            self._buf += chunk
            *lines, self._buf = self._buf.split(b"\n")
            for raw in lines:
                items.extend(self._item(raw, len(raw) + 1))
        if not self.follow:
            if self._buf:  # the last line of a finished file needs no newline
                items.extend(self._item(self._buf, len(self._buf)))
                self._buf = b""
            self.done = True
            self.close()
        return items

    def _item(self, raw: bytes, consumed: int) -> list[Item]:
        self.offset += consumed
        self.line += 1
        try:
            text = raw.decode("utf-8").rstrip("\r")
        except UnicodeDecodeError as exc:
            return [Item(self.line, self.offset, raw.decode("utf-8", errors="replace"),
                         error=RecordError(f"line {self.line} is not UTF-8 text: {exc}"))]
        item = self.decoder.decode(self.line, text, self.offset)
        return [item] if item is not None else []

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


class StreamSource:
    """Lines from a stream (stdin), read by a thread so that ``poll()`` never blocks.

    A stream cannot be read again: each record is spooled as it arrives, and a
    restarted client starts with whatever the stream gives next.
    """

    key = "stdin"

    def __init__(self, fmt: Format, stream: IO[str] | None = None):
        self.decoder = LineDecoder(fmt)
        self.done = False
        self.line = 0
        self._queue: queue.Queue[str | None] = queue.Queue()
        self._thread = threading.Thread(target=self._read, args=(stream or sys.stdin,), daemon=True,
                                        name="teachd-rig-stdin")
        self._thread.start()

    def _read(self, stream: IO[str]) -> None:
        try:
            for text in stream:
                self._queue.put(text)
        finally:
            self._queue.put(None)

    def poll(self, wait_s: float = 0.0) -> list[Item]:
        items: list[Item] = []
        while not self.done:
            try:
                text = self._queue.get(timeout=wait_s) if wait_s and not items else self._queue.get_nowait()
            except queue.Empty:
                break
            if text is None:
                self.done = True
                break
            self.line += 1
            item = self.decoder.decode(self.line, text.rstrip("\r\n"), None)
            if item is not None:
                items.append(item)
        return items

    def close(self) -> None:
        pass


def iter_file(path: str | Path, fmt: Format | None = None) -> Iterator[Item]:
    """Every item of a finished file (tests, replays)."""
    source = FileSource(path, format_for(str(path), fmt))
    yield from source.poll()
