"""Prometheus metrics of the daemon, in one place.

With several worker processes (``teachd serve --workers N``) the serve command
sets ``PROMETHEUS_MULTIPROC_DIR`` before any worker starts, and ``/metrics``
aggregates every worker's samples (prometheus_client's multiprocess mode).
"""

from __future__ import annotations

import os

from prometheus_client import (
    CONTENT_TYPE_LATEST,
    CollectorRegistry,
    Counter,
    Histogram,
    generate_latest,
    multiprocess,
)

_LATENCY_BUCKETS = (0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0)

HTTP_REQUESTS = Counter("teachd_http_requests", "HTTP requests answered", ["method", "route", "status"])
HTTP_LATENCY = Histogram("teachd_http_request_duration_seconds", "time from request to the end of the response",
                         ["method", "route"], buckets=_LATENCY_BUCKETS)
TRIALS = Counter("teachd_trials", "trial records received", ["result"])  # accepted / duplicate
DECISIONS = Counter("teachd_decisions", "decisions recorded", ["action"])
ENGINE_SECONDS = Histogram("teachd_engine_seconds", "time in the teaching engine per request", ["teacher"],
                           buckets=_LATENCY_BUCKETS)
ENGINE_JOBS = Counter("teachd_engine_jobs", "teacher work by where it ran: inline (the event loop), thread (a "
                      "compute thread), process (a compute thread's child process)", ["where"])
LOCK_WAIT_SECONDS = Histogram("teachd_db_lock_wait_seconds",
                              "time to obtain a student's write lock (row lock or SQLite writer)",
                              buckets=_LATENCY_BUCKETS)

SNAPSHOT_CONFLICTS = Counter("teachd_snapshot_conflicts",
                             "decisions recomputed because the student's snapshot moved while they computed",
                             ["use_case"])
DECISIONS_PENDING = Counter("teachd_decisions_pending",
                            "trial posts answered before their decision (it outran the wait budget)")

WRITE_BATCH = Histogram("teachd_sqlite_write_batch_size", "transactions per SQLite group commit",
                        buckets=(1, 2, 4, 8, 16, 32, 64))


_CHILDREN: dict[tuple, object] = {}


def child(metric, *labels: str):
    """``metric.labels(*labels)``, kept: prometheus_client's ``labels()`` costs more than an observation."""
    key = (metric, labels)
    found = _CHILDREN.get(key)
    if found is None:
        found = _CHILDREN[key] = metric.labels(*labels)
    return found


def render() -> tuple[bytes, str]:
    """The exposition text (all workers' samples in multiprocess mode) and its content type."""
    if os.environ.get("PROMETHEUS_MULTIPROC_DIR"):
        registry = CollectorRegistry()
        multiprocess.MultiProcessCollector(registry)
        return generate_latest(registry), CONTENT_TYPE_LATEST
    from prometheus_client import REGISTRY
    return generate_latest(REGISTRY), CONTENT_TYPE_LATEST
