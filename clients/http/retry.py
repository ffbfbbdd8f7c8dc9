"""When and how long to retry. Only what is safe: every request this client sends is idempotent
(trials carry their ids, overrides an override_id, PUT and archive are idempotent by design)."""

from __future__ import annotations

import random
from dataclasses import dataclass

import httpx

RETRY_STATUSES = frozenset({429, 500, 502, 503, 504})


@dataclass(frozen=True)
class RetryPolicy:
    attempts: int = 5  # in all, the first included
    backoff_s: float = 0.1
    max_backoff_s: float = 5.0
    jitter: float = 0.25

    def delay(self, attempt: int, retry_after: str | None = None) -> float:
        """Seconds to wait before attempt ``attempt + 1`` (attempt counts from 1)."""
        if retry_after:
            try:
                return min(float(retry_after), self.max_backoff_s)
            except ValueError:
                pass
        base = min(self.backoff_s * 2 ** (attempt - 1), self.max_backoff_s)
        return base * (1 + self.jitter * random.random())


def retryable_status(status: int) -> bool:
    return status in RETRY_STATUSES


def retryable_error(exc: Exception) -> bool:
    """Connection trouble and timeouts; not mistakes in the request."""
    return isinstance(exc, httpx.TransportError)


DEFAULT_RETRY = RetryPolicy()
NO_RETRY = RetryPolicy(attempts=1)
