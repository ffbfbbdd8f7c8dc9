"""Issue 13, the HTTP side, through real ``teachd serve`` processes on loopback.

D: a graceful stop (SIGTERM) ends within a bounded time and answers 503 with
Retry-After, never 500, to what it cuts short. F: connections that trickle
their headers or body are closed within their deadlines, idle keep-alive
connections within ``keep_alive_s``; a key over its cap of requests in flight
gets 429. H: no redirect built from the Host header; HEAD on GET routes; a
revoked key refused on every worker within ``revocation_check_s``.

Times are stated with their slack: this machine is slow and shared, so each
bound is the setting plus a few seconds, far below what failed before (no
close at all, or a 10 s stop).
"""

from __future__ import annotations

import asyncio
import contextlib
import selectors
import signal
import socket
import threading
import time
from types import SimpleNamespace
from urllib.parse import urlsplit

import httpx
import pytest

from clients.testing import local_server
from server.api.auth import Authentication, Authenticator
from server.store import Principal, Store

from .conftest import serve

BODY = {"curriculum": {"kind": "discrete", "levels": 4}, "teacher": {"name": "adaptive"}, "seed": 3}
FAST = {"TEACHD_HEADER_TIMEOUT_S": "1", "TEACHD_BODY_TIMEOUT_S": "1", "TEACHD_KEEP_ALIVE_S": "1"}
SLACK_S = 3.0


@pytest.fixture(scope="module")
def fast_server():
    """A server with 1 s deadlines for headers, bodies and idle keep-alive."""
    with local_server(env=FAST) as s:
        yield s


def connect(url: str) -> socket.socket:
    parts = urlsplit(url)
    return socket.create_connection((parts.hostname, parts.port), timeout=5)


def read_answer(sock: socket.socket, timeout_s: float) -> bytes:
    """What the server sends until it closes the connection, or until ``timeout_s``."""
    sock.settimeout(0.2)
    data, deadline = b"", time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            chunk = sock.recv(65536)
        except TimeoutError:
            continue
        except OSError:
            break
        if not chunk:
            break
        data += chunk
    return data


def status_of(answer: bytes) -> int | None:
    return int(answer.split(b" ", 2)[1]) if answer.startswith(b"HTTP/1.1 ") else None


def trickle(sockets: list[socket.socket], first: bytes, byte: bytes, limit_s: float) -> dict[int, tuple[float, bytes]]:
    """Send ``first`` on every socket, then one ``byte`` every 0.2 s on each still open, until all are closed
    or ``limit_s``; for each closed one (by index): when (seconds after the start) and what it received."""
    start = time.monotonic()
    for s in sockets:
        s.sendall(first)
        s.setblocking(False)
    sel = selectors.DefaultSelector()
    for i, s in enumerate(sockets):
        sel.register(s, selectors.EVENT_READ, i)
    closed: dict[int, tuple[float, bytes]] = {}
    received: dict[int, bytes] = {}
    next_byte = start
    while len(closed) < len(sockets) and time.monotonic() - start < limit_s:
        for key, _ in sel.select(timeout=0.05):
            i = key.data
            try:
                chunk = sockets[i].recv(65536)
            except (BlockingIOError, InterruptedError):
                continue
            except OSError:
                chunk = b""
            if chunk:
                received[i] = received.get(i, b"") + chunk
            else:
                closed[i] = (time.monotonic() - start, received.get(i, b""))
                sel.unregister(sockets[i])
        if time.monotonic() >= next_byte:
            next_byte += 0.2
            for i, s in enumerate(sockets):
                if i not in closed:
                    with contextlib.suppress(OSError):  # closed by the server: select says so next
                        s.send(byte)
    sel.close()
    return closed


# --- D: a graceful stop under way ------------------------------------------------------------------------------

def test_a_graceful_stop_refuses_a_body_still_arriving_with_503_and_ends_promptly():
    """Before: uvicorn waited its whole 10 s for the body, then cancelled the request: a 500."""
    with local_server() as server:
        sock = connect(server.url)
        sock.sendall(b"POST /v1/students/d1/trials HTTP/1.1\r\nHost: t\r\nContent-Type: application/json\r\n"
                     b"Authorization: Bearer " + server.key.encode() + b"\r\nContent-Length: 200\r\n\r\n{\"tri")
        time.sleep(0.3)  # the request is in its body read
        stopped = time.monotonic()
        server.process.send_signal(signal.SIGTERM)
        answer = read_answer(sock, timeout_s=6)
        server.process.wait(10)
        took = time.monotonic() - stopped
    assert status_of(answer) == 503, answer[:300]
    assert b"retry-after: 1" in answer.lower() and b"shutting-down" in answer
    assert took < 1 + SLACK_S, f"the stop took {took:.1f} s"


def test_a_request_still_waiting_when_the_stop_gives_up_answers_503_not_500():
    """A long poll for a planner's decision outlasts the stop's wait (0.5 s here) and is cancelled: 503 with
    Retry-After. Before: uvicorn's 500, after 10 s."""
    env = {"TEACHD_SHUTDOWN_TIMEOUT_S": "0.5", "TEACHD_DECISION_WAIT_S": "0", "TEACHD_MAX_SIMULATIONS": "1000000"}
    pomcp = {"curriculum": {"kind": "discrete", "levels": 6}, "decide_every": 1, "seed": 1,
             "teacher": {"name": "pomcp", "params": {"simulations": 1_000_000}}}
    with local_server(env=env) as server, httpx.Client(base_url=server.url, timeout=60,
                                                       headers={"Authorization": f"Bearer {server.key}"}) as http:
        assert http.put("/v1/students/d2", json=pomcp).status_code == 201
        posted = http.post("/v1/students/d2/trials", json={"trials": [{"trial_id": "t1", "level": 1,
                                                                         "outcome": "success"}]})
        assert posted.status_code == 200 and posted.json()["decision_pending"], posted.text
        answers: list[httpx.Response | Exception] = []

        def poll():
            try:
                answers.append(http.get("/v1/students/d2/assignment", params={"wait": 30}))
            except httpx.HTTPError as exc:
                answers.append(exc)
        poller = threading.Thread(target=poll)
        poller.start()
        time.sleep(0.5)  # the poll waits for the decision (a million simulations take seconds)
        assert not answers, "the decision was too quick to be waited for; the test needs a slower one"
        stopped = time.monotonic()
        server.process.send_signal(signal.SIGTERM)
        poller.join(30)
        took = time.monotonic() - stopped
    assert len(answers) == 1 and isinstance(answers[0], httpx.Response), answers
    r = answers[0]
    assert r.status_code == 503, r.text
    assert r.headers["retry-after"] == "1" and r.json()["code"] == "shutting-down"
    assert took < 0.5 + SLACK_S, f"answered {took:.1f} s after the stop began"


# --- F: connections ---------------------------------------------------------------------------------------------

def test_sixty_connections_trickling_headers_are_closed_within_the_header_timeout(fast_server):
    """Before: uvicorn's only timer stops at a connection's first byte; none was closed."""
    sockets = [connect(fast_server.url) for _ in range(60)]
    try:
        closed = trickle(sockets, b"GET /livez HTTP/1.1\r\nHost: t\r\nX-Slow: ", b"a", limit_s=1 + SLACK_S)
    finally:
        for s in sockets:
            s.close()
    assert len(closed) == 60, f"{60 - len(closed)} of 60 connections still open after {1 + SLACK_S} s"
    assert all(status_of(got) in (408, None) for _, got in closed.values())
    assert max(t for t, _ in closed.values()) >= 0.9  # the deadline, not a refusal at once


def test_sixty_connections_trickling_bodies_get_408_within_the_body_timeout(fast_server):
    """Before: a body that never ends was waited for forever."""
    sockets = [connect(fast_server.url) for _ in range(60)]
    head = (b"POST /v1/students/f1/trials HTTP/1.1\r\nHost: t\r\nContent-Type: application/json\r\n"
            b"Content-Length: 100000\r\n\r\n{")
    try:
        closed = trickle(sockets, head, b" ", limit_s=1 + SLACK_S)
    finally:
        for s in sockets:
            s.close()
    assert len(closed) == 60, f"{60 - len(closed)} of 60 connections still open after {1 + SLACK_S} s"
    assert {status_of(got) for _, got in closed.values()} == {408}
    assert all(b"request-timeout" in got for _, got in closed.values())


def test_an_idle_keep_alive_connection_is_closed_after_keep_alive_s(fast_server):
    sock = connect(fast_server.url)
    sock.sendall(b"GET /livez HTTP/1.1\r\nHost: t\r\n\r\n")
    start = time.monotonic()
    answer = read_answer(sock, timeout_s=1 + SLACK_S)
    took = time.monotonic() - start
    sock.close()
    assert status_of(answer) == 200
    assert 0.9 <= took < 1 + SLACK_S, f"closed after {took:.1f} s"


def test_a_key_over_its_cap_of_requests_in_flight_gets_429_with_retry_after():
    """The cap is the Authentication layer's (per worker); here two slots, held by requests the app keeps open."""
    release = asyncio.Event()

    async def slow_app(scope, receive, send):
        await release.wait()
        await send({"type": "http.response.start", "status": 200, "headers": [(b"content-length", b"2")]})
        await send({"type": "http.response.body", "body": b"ok"})

    auth = Authenticator(store=None, ttl_s=5, dev_principal=Principal(tenant_id=1, tenant="dev"),  # type: ignore
                         max_in_flight=2)
    app = Authentication(slow_app, app_state=SimpleNamespace(auth=auth))

    async def scenario():
        async with httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://t") as c:
            held = [asyncio.create_task(c.get("/v1/students")) for _ in range(2)]
            await asyncio.sleep(0.05)
            over = await c.get("/v1/students")
            release.set()
            done = await asyncio.gather(*held)
            after = await c.get("/v1/students")
        return over, done, after

    over, done, after = asyncio.run(scenario())
    assert over.status_code == 429 and over.headers["retry-after"] == "1"
    assert over.json()["code"] == "too-many-requests"
    assert [r.status_code for r in done] == [200, 200] and after.status_code == 200  # slots given back


# --- H: redirects, HEAD, revocation ----------------------------------------------------------------------------

def test_a_trailing_slash_is_never_redirected_to_the_host_header(fast_server):
    """Before: 307 to http://evil.example/v1/students."""
    r = httpx.get(f"{fast_server.url}/v1/students/", headers={"Host": "evil.example",
                                                             "Authorization": f"Bearer {fast_server.key}"})
    assert "evil.example" not in r.headers.get("location", "")
    assert r.status_code == 404, r.text


def test_head_on_a_get_route_answers_the_gets_headers_without_a_body(fast_server):
    """Before: 405."""
    h = {"Authorization": f"Bearer {fast_server.key}"}
    assert httpx.put(f"{fast_server.url}/v1/students/h1", json=BODY, headers=h).status_code in (200, 201)
    for path in ("/livez", "/v1/students/h1", "/v1/students/h1/trials"):
        got, head = httpx.get(fast_server.url + path, headers=h), httpx.head(fast_server.url + path, headers=h)
        assert head.status_code == got.status_code == 200, (path, head.status_code)
        assert head.content == b""
        assert head.headers["content-type"] == got.headers["content-type"]
        assert head.headers["content-length"] == got.headers["content-length"] == str(len(got.content))
    assert httpx.head(f"{fast_server.url}/v1/students/nobody", headers=h).status_code == 404
    assert httpx.head(f"{fast_server.url}/v1/students").status_code == 401


def revocation_seen_after(url: str, db_url: str, tenant: str) -> tuple[float | None, int, list[int]]:
    """Revoke a fresh key of ``tenant`` that every worker has cached; (seconds from the revocation to the last 200
    seen, requests sent in the 1.5 s after it, the statuses of 40 requests after that). Each request opens its own
    connection, so they spread over the workers."""
    store = Store(db_url)
    try:
        created = store.create_key(tenant, "revoke-me")
        with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {created.key}"}, timeout=10,
                          limits=httpx.Limits(max_keepalive_connections=0)) as http:
            assert all(http.get("/v1/students").status_code == 200 for _ in range(40))  # cached on every worker
            store.revoke_key(created.info.key_id)
            revoked = time.monotonic()
            last_ok, sent = None, 0
            while time.monotonic() - revoked < 1.5:
                sent += 1
                if http.get("/v1/students").status_code == 200:
                    last_ok = time.monotonic() - revoked
            tail = [http.get("/v1/students").status_code for _ in range(40)]
    finally:
        store.close()
    return last_ok, sent, tail


def check_revocation(url: str, db_url: str, label: str) -> None:
    last_ok, sent, tail = revocation_seen_after(url, db_url, "revocation")
    assert set(tail) == {401}, tail
    # revocation_check_s is 0.1 s: a 200 later than that (plus a query and a request) is a key still trusted.
    assert last_ok is None or last_ok < 0.5, f"a 200 {last_ok:.2f} s after the revocation"
    print(f"\n{label}: last 200 {last_ok} s after the revocation; {sent} requests in the 1.5 s after it")


def test_a_revoked_key_is_refused_at_once(fast_server):
    """Before: the worker trusted its cached key for 5 s."""
    check_revocation(fast_server.url, fast_server.db_url, "sqlite, 1 worker")


@pytest.mark.postgres
def test_a_revoked_key_is_refused_on_every_worker_of_postgresql_within_the_revocation_check():
    with serve("postgres", workers=2) as server:
        check_revocation(server.url, server.db_url, "postgres, 2 workers")
