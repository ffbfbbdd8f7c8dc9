"""/docs and /redoc load nothing from another host, and the request examples in the OpenAPI document work."""

from __future__ import annotations

import re

import httpx
import pytest

from clients.testing import local_server

REFERENCE = re.compile(r"""(?:src|href)\s*=\s*["']([^"']+)["']""")


@pytest.fixture(scope="module")
def daemon():
    with local_server() as s, httpx.Client(base_url=s.url, headers={"Authorization": f"Bearer {s.key}"},
                                           timeout=30) as http:
        yield http


@pytest.mark.parametrize("page, assets", [("/docs", {"swagger-ui-bundle.js", "swagger-ui.css"}),
                                          ("/redoc", {"redoc.standalone.js"})])
def test_the_docs_pages_load_every_asset_from_the_daemon(daemon, page, assets):
    r = daemon.get(page)
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    assert "://" not in r.text  # no other host named anywhere: no CDN, no fonts, no validator badge
    referenced = REFERENCE.findall(r.text)
    assert {url.rsplit("/", 1)[-1] for url in referenced} >= assets
    for url in referenced:
        assert url.startswith("/") and not url.startswith("//"), url
        got = daemon.get(url)
        assert got.status_code == 200 and len(got.content) > 100, url
    assert daemon.get("/openapi.json").status_code == 200
    for licence in ("/static/swagger-ui/LICENSE", "/static/redoc/LICENSE"):
        assert daemon.get(licence).status_code == 200


def test_the_request_examples_of_the_main_bodies_are_accepted(daemon):
    schemas = daemon.get("/openapi.json").json()["components"]["schemas"]
    students = schemas["StudentCreate"]["examples"]
    assert len(students) == 2 and schemas["TrialBatch"]["examples"] and schemas["OverrideCreate"]["examples"]
    for i, body in enumerate(students):
        r = daemon.put(f"/v1/students/example-{i}", json=body)
        assert r.status_code == 201, r.text
    for body in schemas["TrialBatch"]["examples"]:
        r = daemon.post("/v1/students/example-0/trials", json=body)
        assert r.status_code == 200 and r.json()["accepted"] == len(body["trials"]), r.text
    for body in schemas["OverrideCreate"]["examples"]:
        r = daemon.post("/v1/students/example-0/override", json=body)
        assert r.status_code == 200 and r.json()["level"] == body["level"], r.text
