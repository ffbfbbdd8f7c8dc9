"""``/metrics`` answers a client on loopback, and anyone else only with ``Authorization: Bearer
<TEACHD_METRICS_TOKEN>`` (docs/deploy.md, "Metrics")."""

from __future__ import annotations

import httpx

from clients.testing import local_server


def test_metrics_answer_loopback_only_by_default():
    with local_server() as s:
        assert httpx.get(s.url + "/metrics").status_code == 200
        # A client the proxy forwarded (uvicorn takes X-Forwarded-For from 127.0.0.1): not loopback.
        r = httpx.get(s.url + "/metrics", headers={"X-Forwarded-For": "203.0.113.7"})
        assert r.status_code == 403 and r.json()["code"] == "metrics-restricted", r.text
        assert "TEACHD_METRICS_TOKEN" in r.json()["detail"] and "http_requests" not in r.text


def test_metrics_answer_the_holder_of_the_token_from_anywhere():
    with local_server(env={"TEACHD_METRICS_TOKEN": "scrape-secret-123"}) as s:
        away = {"X-Forwarded-For": "203.0.113.7"}
        assert httpx.get(s.url + "/metrics", headers={**away, "Authorization": "Bearer scrape-secret-123"}
                         ).status_code == 200
        assert httpx.get(s.url + "/metrics", headers={**away, "Authorization": "Bearer wrong"}).status_code == 403
        assert httpx.get(s.url + "/metrics", headers={**away, "Authorization": f"Bearer {s.key}"}).status_code == 403
        assert httpx.get(s.url + "/metrics").status_code == 200  # loopback still
