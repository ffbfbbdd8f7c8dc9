"""``clients.testing.local_server``: on a port of one's choosing."""

from __future__ import annotations

import httpx
import pytest

from clients.testing import free_port, local_server


def test_local_server_serves_on_the_port_asked_for_and_says_when_it_is_taken():
    port = free_port()
    with local_server(port=port) as s:
        assert (s.port, s.url) == (port, f"http://127.0.0.1:{port}")
        assert httpx.get(f"http://127.0.0.1:{port}/readyz").status_code == 200
        with pytest.raises(RuntimeError, match=f"port {port} is taken"), local_server(port=port):
            pass
    with pytest.raises(ValueError, match="not a TCP port"), local_server(port=70000):
        pass
