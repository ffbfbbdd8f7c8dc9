"""Answers bounded by bytes (issue 13, F): one listing of students who each carry large metadata.

Creates ``--students`` students with ``--metadata-kb`` of metadata each on a fresh server, then follows
``GET /v1/students?limit=1000`` from page to page, and prints the pages, the largest one and the serving
process's resident memory before and after the listing (Linux VmRSS). The server runs with its default
settings (``TEACHD_MAX_PAGE_BYTES``: 4 MiB)::

    .venv/bin/python -m benchmarks.page_bytes [--postgres URL] [--students 300] [--metadata-kb 60]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import httpx

from .servers import start_backend

BODY = {"curriculum": {"kind": "discrete", "levels": 3}, "teacher": {"name": "adaptive"}}


def rss_mib(pid: int) -> int:
    return int(Path(f"/proc/{pid}/status").read_text().split("VmRSS:")[1].split()[0]) // 1024


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--postgres", help="a PostgreSQL URL (a fresh schema is made and dropped); default SQLite")
    parser.add_argument("--students", type=int, default=300)
    parser.add_argument("--metadata-kb", type=int, default=60)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as workdir:
        target = start_backend("postgresql" if args.postgres else "sqlite", args.postgres, 1, Path(workdir),
                               "page_bytes")
        try:
            headers = {"Authorization": f"Bearer {target.key}"} if target.key else {}
            with httpx.Client(base_url=target.url, headers=headers, timeout=120) as c:
                blob = "x" * (args.metadata_kb * 1000)
                for i in range(args.students):
                    r = c.put(f"/v1/students/big-{i:05d}", json={**BODY, "metadata": {"blob": blob}})
                    r.raise_for_status()
                before = rss_mib(target.process.pid)
                sizes, items, after, started = [], 0, None, time.perf_counter()
                while True:
                    r = c.get("/v1/students", params={"limit": 1000, **({"after": after} if after else {})})
                    r.raise_for_status()
                    sizes.append(len(r.content))
                    items += len(r.json()["items"])
                    after = r.json()["next_after"]
                    if after is None:
                        break
                print(json.dumps({"backend": target.name, "students": args.students, "metadata_kb": args.metadata_kb,
                                  "pages": len(sizes), "items": items, "largest_page_mb": round(max(sizes) / 1e6, 2),
                                  "rss_mib_before": before, "rss_mib_after": rss_mib(target.process.pid),
                                  "listing_s": round(time.perf_counter() - started, 2)}))
        finally:
            target.stop()


if __name__ == "__main__":
    main()
