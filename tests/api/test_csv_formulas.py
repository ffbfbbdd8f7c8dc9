"""Every CSV export is safe to open in a spreadsheet: a text cell that a spreadsheet would take for a formula
(starting with = + - @, a tab or a carriage return) is written with a single quote before it; numbers stay
numbers, negative ones too."""

from __future__ import annotations

import asyncio
import csv
import io
import json
from dataclasses import dataclass

import httpx
import pytest

from clients.testing import local_server
from server.api.routers import exports

FORMULAS = ['=HYPERLINK("http://evil.example/?"&A1,"click")', "@SUM(1+1)*cmd|x", "+1+1", "-2+3", "\tx=1",
            "\r=1"]
DANGEROUS = ("=", "+", "-", "@", "\t", "\r")


@pytest.fixture(scope="module")
def lab():
    with local_server() as s, httpx.Client(base_url=s.url, headers={"Authorization": f"Bearer {s.key}"},
                                           timeout=30) as http:
        assert http.put("/v1/students/f1", json={"curriculum": {"kind": "discrete", "levels": 4},
                                                 "teacher": {"name": "incremental"}}).status_code == 201
        trials = [{"trial_id": f"t{i}", "session_id": text, "rig_id": FORMULAS[-1 - i], "level": 1,
                   "outcome": "success", "params": {"note": "=1+1"}} for i, text in enumerate(FORMULAS)]
        r = http.post("/v1/students/f1/trials", json={"trials": trials})
        assert r.status_code == 200, r.text
        assert http.post("/v1/students/f1/override", json={"level": 2, "reason": "=cmd|' /C calc'!A0"}
                         ).status_code == 200
        yield http


def _rows(text: str) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(text)))


@pytest.mark.parametrize("path", ["/v1/trials?format=csv", "/v1/students/f1/trials?format=csv",
                                  "/v1/students/f1/sessions?format=csv", "/v1/students/f1/decisions?format=csv"])
def test_no_cell_of_any_export_reads_as_a_formula(lab, path):
    r = lab.get(path)
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    rows = _rows(r.text)
    assert rows
    for row in rows:
        for cell in row.values():
            if cell.startswith(DANGEROUS):
                float(cell)  # only a number may start so; anything else is a ValueError here
    if "session_id" in rows[0]:
        shown = [row["session_id"] for row in rows]
        assert shown == [f"'{text}" for text in FORMULAS]


def test_the_rigs_of_a_session_and_a_decisions_reason_are_quoted_too(lab):
    sessions = _rows(lab.get("/v1/students/f1/sessions?format=csv").text)
    assert all(not row["rigs"].startswith(DANGEROUS) for row in sessions)
    reasons = [row["reason"] for row in _rows(lab.get("/v1/students/f1/decisions?format=csv").text)]
    assert "'=cmd|' /C calc'!A0" in reasons


def test_jsonl_is_left_as_it_was_sent(lab):
    lines = lab.get("/v1/students/f1/trials?format=jsonl").text.splitlines()
    assert [json.loads(line)["session_id"] for line in lines] == FORMULAS


@pytest.mark.parametrize("value, cell", [
    ("=1+1", "'=1+1"), ("+1", "'+1"), ("-1", "'-1"), ("@x", "'@x"), ("\tx", "'\tx"), ("\rx", "'\rx"),
    ("a=1", "a=1"), ("", ""), ("'=already", "'=already"), (-1, -1), (-2.5, -2.5), (0, 0), (True, True), (None, None),
])
def test_a_cell(value, cell):
    assert exports.csv_text(value) == cell


def test_the_writer_keeps_negative_numbers_numbers():
    @dataclass
    class Row:
        a: float
        b: str
        c: int

    response = exports.stream(iter([[Row(-1.5, "-1.5", -3)]]), Row, "csv", "x")

    async def read() -> bytes:
        return b"".join([chunk async for chunk in response.body_iterator])  # type: ignore[misc]
    assert asyncio.run(read()).decode().splitlines() == ["a,b,c", "-1.5,'-1.5,-3"]
