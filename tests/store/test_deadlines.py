"""The watchdog behind the PostgreSQL deadlines (``server.store.deadlines``), on a socket pair: no database."""

from __future__ import annotations

import socket
import time

from server.store.deadlines import Watchdog


def test_a_call_blocked_past_its_deadline_is_woken_and_a_disarmed_one_is_left_alone():
    watchdog = Watchdog()
    a, b = socket.socketpair()
    c, d = socket.socketpair()
    with a, b, c, d:
        with watchdog.deadline(c.fileno(), 0.3) as spared:  # disarmed in time: never fires
            pass
        t0 = time.monotonic()
        with watchdog.deadline(a.fileno(), 0.3) as armed:
            assert a.recv(1) == b""  # the peer sends nothing: only the shutdown ends the wait (EOF)
        waited = time.monotonic() - t0
        assert armed is not None and armed.fired and spared is not None and not spared.fired
        assert 0.3 <= waited < 0.3 + Watchdog.RESOLUTION_S + 1.0, waited  # resolution, and a loaded machine
        d.sendall(b"x")
        assert c.recv(1) == b"x"  # the spared socket still works


def test_no_deadline_means_none():
    with Watchdog().deadline(0, None) as armed:
        assert armed is None
