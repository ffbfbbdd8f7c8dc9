"""Issue 13's HTTP measurements: what the middleware stack costs a request, and how soon a revoked key is refused.

    python -m benchmarks.http_hardening stack            # CPU per request of the stack around a no-op endpoint
    python -m benchmarks.http_hardening revocation --backend postgres --workers 2 --postgres URL

``stack`` times the app's middleware (``Metrics`` ... ``Authentication``, a cached key, a 120-byte trial
post) around an endpoint that does nothing, in CPU time (less disturbed by other processes than the wall
clock), best of 3 x 10,000; it also counts the revocation queries the stack made. Run it with PYTHONPATH at
another tree (``git archive REV | tar -x -C DIR``) to compare commits; the layers it finds are the ones that
tree has. ``revocation`` runs ``teachd serve``, and 5 times: creates a key, has 4 threads use it on fresh
connections (spread over the workers) until 40 requests passed, revokes it, and reports the latest start of
a request that still got 200 after the revocation's commit.
"""

from __future__ import annotations

import argparse
import asyncio
import inspect
import tempfile
import threading
import time
from pathlib import Path
from types import SimpleNamespace

BODY = b'{"trials":[{"trial_id":"x-1","level":1,"outcome":"success"}]}' + b" " * 60


def stack() -> None:
    from server.api import middleware as mw
    from server.api.auth import Authentication, Authenticator
    from server.store import Principal

    class Store:
        queries = 0

        def authenticate(self, key):
            return Principal(1, "t", "000000000abc")

        def revocations(self):
            Store.queries += 1
            return 0

    async def endpoint(scope, receive, send):
        await receive()
        await send({"type": "http.response.start", "status": 200, "headers": [(b"content-length", b"2")]})
        await send({"type": "http.response.body", "body": b"ok"})

    params = inspect.signature(Authenticator).parameters
    kw = {k: v for k, v in {"revocation_check_s": 0.1, "max_in_flight": 128}.items() if k in params}
    app = Authentication(endpoint, app_state=SimpleNamespace(auth=Authenticator(Store(), 5.0, None, **kw)))
    app = mw.BodyLimit(app, max_bytes=1 << 20)
    layers = ["BodyLimit", "Authentication"]
    for name in ("HeadAsGet", "Stopping"):
        if hasattr(mw, name):
            app, layers = getattr(mw, name)(app), [name, *layers]
    app = mw.Metrics(app)
    scope = {"type": "http", "method": "POST", "path": "/v1/students/s/trials", "query_string": b"", "headers": [
        (b"authorization", b"Bearer tdk_000000000abc_secret"), (b"content-type", b"application/json"),
        (b"content-length", str(len(BODY)).encode())]}

    async def receive():
        return {"type": "http.request", "body": BODY, "more_body": False}

    async def send(message):
        pass

    async def run() -> float:
        best = float("inf")
        for _ in range(3):
            t = time.process_time()
            for _ in range(10_000):
                await app(dict(scope), receive, send)
            best = min(best, (time.process_time() - t) / 10_000)
        return best

    began = time.monotonic()
    best = asyncio.run(run())
    print(f"Metrics, {', '.join(layers)}: {best * 1e6:.1f} us CPU per request; {Store.queries} revocation "
          f"queries in {time.monotonic() - began:.1f} s")


def revocation(backend: str, workers: int, postgres: str | None) -> None:
    import httpx

    from server.store import Store

    from .servers import bench_env, postgres_schema, start_teachd

    workdir = Path(tempfile.mkdtemp(prefix="teachd-revoke-"))
    if backend == "sqlite":
        target = start_teachd("sqlite", f"sqlite:///{workdir / 'r.db'}", workdir, bench_env(), cpu=None,
                              extra_args=["--workers", str(workers)])
        db_url = f"sqlite:///{workdir / 'r.db'}"
    else:
        if not postgres:
            raise SystemExit("--backend postgres needs --postgres URL")
        db_url, drop = postgres_schema(postgres)
        target = start_teachd("postgres", db_url, workdir, bench_env(), cleanup=[drop], cpu=None,
                              extra_args=["--workers", str(workers)])
    store = Store(db_url)
    try:
        for k in range(5):
            created = store.create_key("revocation", f"k{k}")
            seen: list[tuple[float, int]] = []  # (start, status)
            stop = threading.Event()

            def client(key=created.key, seen=seen, stop=stop):
                with httpx.Client(base_url=target.url, headers={"Authorization": f"Bearer {key}"}, timeout=10,
                                  limits=httpx.Limits(max_keepalive_connections=0)) as http:
                    while not stop.is_set():
                        started = time.monotonic()
                        seen.append((started, http.get("/v1/students").status_code))

            threads = [threading.Thread(target=client) for _ in range(4)]
            for t in threads:
                t.start()
            deadline = time.monotonic() + 60
            while sum(s == 200 for _, s in seen) < 40 and time.monotonic() < deadline:
                time.sleep(0.02)
            store.revoke_key(created.info.key_id)
            committed = time.monotonic()
            time.sleep(1.0)
            stop.set()
            for t in threads:
                t.join()
            late = [started - committed for started, s in seen if s == 200 and started > committed]
            after = [s for started, s in seen if started > committed + 0.2]
            print(f"revocation {k + 1}: latest start of a 200 after the commit: "
                  f"{f'{max(late) * 1000:.0f} ms' if late else 'none'}; requests started later than 0.2 s: "
                  f"{len(after)}, all 401: {set(after) == {401}}")
    finally:
        store.close()
        target.stop()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("what", choices=["stack", "revocation"])
    p.add_argument("--backend", choices=["sqlite", "postgres"], default="sqlite")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--postgres", default=None, help="an admin URL; a fresh schema is used and dropped")
    args = p.parse_args()
    if args.what == "stack":
        stack()
    else:
        revocation(args.backend, args.workers, args.postgres)


if __name__ == "__main__":
    main()
