"""Settings of the daemon, from ``TEACHD_*`` environment variables (pydantic-settings).

``teachd serve`` flags override the environment; the worker processes of
``--workers N`` read the same variables, which the serve command sets.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

DEFAULT_PORT = 8470


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="TEACHD_", extra="ignore")

    db_url: str = Field("sqlite:///teachd.db", description="sqlite:///PATH (default, a file in the working "
                        "directory) or postgresql://USER@HOST/DB")
    host: str = "127.0.0.1"
    port: int = Field(DEFAULT_PORT, ge=0, le=65535)
    workers: int = Field(1, ge=1, le=256, description="worker processes (PostgreSQL: scale freely; SQLite: keep 1)")
    dev: bool = Field(False, description="no keys: every request acts for the dev tenant; loopback only")
    dev_tenant: str = "dev"
    max_body_bytes: int = Field(1_048_576, ge=1024, le=64 * 1_048_576,
                                description="largest request body accepted; larger gets 413")
    max_json_depth: int = Field(32, ge=1, le=128, description="deepest nesting of objects and arrays in one "
                                "free-form JSON field (a trial's params, a student's metadata); deeper gets 422")
    max_json_members: int = Field(10_000, ge=1, le=1_000_000, description="keys and items in all in one "
                                  "free-form JSON field; more gets 422")
    max_json_bytes: int = Field(65_536, ge=64, le=64 * 1_048_576, description="largest free-form JSON field, "
                                "as UTF-8 JSON; larger gets 422")
    max_page_bytes: int = Field(4 * 1_048_576, ge=1024, le=1024 * 1_048_576, description="about the most a page "
                                "of a list (students, trials, decisions) carries: a page ends when its budget is "
                                "spent (at least one item), with the cursor of the next")
    session_s: int = Field(12 * 3600, ge=60, le=30 * 24 * 3600,
                           description="how long a dashboard sign-in lasts (the session cookie's lifetime)")
    key_cache_s: float = Field(5.0, ge=0.0, le=300.0,
                               description="how long a verified key is trusted before it is checked again "
                               "(revocations are seen sooner: revocation_check_s)")
    revocation_check_s: float = Field(0.1, ge=0.0, le=60.0, description="how stale a worker's view of key "
                                      "revocations may be: a revoked key stops working on every worker within "
                                      "this time (one cheap query per worker per period, when busy; 0: every "
                                      "request)")
    key_max_in_flight: int = Field(128, ge=0, le=100_000, description="requests one key may have in flight at "
                                   "once in one worker process; more get 429 with Retry-After (0: no cap)")
    header_timeout_s: float = Field(10.0, ge=0.1, le=600.0, description="how long a connection may take to send "
                                    "a request's headers (from connecting or the previous answer); then it is "
                                    "closed")
    body_timeout_s: float = Field(10.0, ge=0.1, le=600.0, description="how long a request's body may take to "
                                  "arrive; slower gets 408")
    keep_alive_s: int = Field(5, ge=1, le=600, description="an idle keep-alive connection is closed after this "
                              "long")
    shutdown_timeout_s: float = Field(5.0, ge=0.0, le=600.0, description="a graceful stop (SIGTERM) waits this "
                                      "long for the requests in flight, then answers those left 503 with "
                                      "Retry-After; a body still arriving gets 1 s")
    db_pool_size: int = Field(16, ge=1, le=512)
    db_max_overflow: int = Field(16, ge=0, le=512)
    db_connect_timeout_s: float = Field(5.0, ge=1.0, le=600.0, description="PostgreSQL: how long connecting may "
                                        "take (whole seconds, at least 2); `teachd serve` gives up starting after it")
    db_statement_timeout_s: float = Field(10.0, ge=0.0, le=3600.0, description="PostgreSQL: the server cancels a "
                                          "statement that runs longer, and teachd gives up on a call with no "
                                          "answer 2 s after (a partition): 503 (0: neither; migrations: none)")
    db_idle_in_transaction_timeout_s: float = Field(30.0, ge=0.0, le=3600.0, description="PostgreSQL: the "
                                                    "server ends a session idle inside a transaction this long")
    db_keepalives_idle_s: int = Field(10, ge=1, le=3600, description="PostgreSQL: TCP keepalives start after "
                                      "this long idle (3 probes, a third of it apart)")
    sqlite_busy_timeout_s: float = Field(5.0, ge=0.0, le=600.0)
    sqlite_synchronous: Literal["full", "normal"] = Field(
        "normal", description="normal: acknowledged writes survive a crash of teachd; full: a power cut too (slower)")
    decision_wait_s: float = Field(2.0, ge=0.0, le=60.0,
                                   description="how long a trial post waits for its decision; longer, it answers "
                                   "decision_pending and the client picks the decision up with "
                                   "GET .../assignment?wait=S")
    max_simulations: int = Field(200_000, ge=1, le=1_000_000,
                                 description="compute budget per decision: planner simulations one decision may "
                                 "run (POMCP's simulations); a student asking for more is refused")
    compute_threads: int = Field(0, ge=0, le=256, description="threads that run teachers (0: one per core)")
    tenant_compute_threads: int = Field(0, ge=0, le=256, description="compute threads one tenant may hold at "
                                        "once (0: all of them; tenants take turns either way)")
    compute_nice: int = Field(10, ge=0, le=19, description="how much lower than request handling the compute "
                              "threads run (Linux nice, per thread); 0: the same priority")
    compute_processes: bool = Field(False, description="expensive teacher work (a planner's decisions) runs in a "
                                    "child process of each compute thread, sharing no GIL with request handling "
                                    "(costs a copy of the belief each way; on 2 cores the threads measured faster)")
    metrics_token: str = Field("", description="/metrics answers clients on loopback; with this set, also any "
                               "client that sends `Authorization: Bearer <this token>` (a Prometheus elsewhere)")
    threads: int = Field(40, ge=1, le=1024, description="threads for blocking work (database, teacher steps)")
    log_level: Literal["debug", "info", "warning", "error"] = "info"
    access_log: bool = False
