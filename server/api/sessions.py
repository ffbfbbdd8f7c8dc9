"""Dashboard sessions: a person signs in with a key, and the browser then holds a session, never the key.

Every sign-in is a key of its own, the *sign-in key*: made when the person signs in, in the tenant of the person's
key and with its scope, labelled ``dashboard sign-in of <key_id>`` (``teachd keys list`` shows it), its secret
thrown away at once, so it can never be sent as a key. The cookie holds two session tokens (``Store.open_session``:
each names its key, says when it expires and is signed with its key's stored hash), the person's key's and the
sign-in key's, joined by ``.``. A session is valid while both are:

* revoking the person's key ends every session it opened;
* signing out revokes the sign-in key, which ends that session only, and reaches every worker on every host the
  way any revoked key does, through the database (``auth``: each worker sees a revocation within
  ``revocation_check_s``), with no second mechanism;
* two sign-ins never share a token (each has its own sign-in key).

A request of a session acts for the person's key: its scope, and its id in what the request records.

The halves of two sessions cannot be joined into a third: the sign-in key's label must name the person's key
(read once per worker and sign-in key, as a label never changes), so a session signed out stays out even for
someone who holds a live session of another key of the tenant.

A form of a session carries ``csrf_token(session)``, an HMAC of the session token: only a page of that session can
show it (the cookie is HttpOnly), and whoever can plant a cookie for the site still cannot make it.
"""

from __future__ import annotations

import hashlib
import hmac
from collections import OrderedDict
from threading import Lock

from ..store import Principal, Store

SIGN_IN_LABEL = "dashboard sign-in of "
_SEPARATOR = "."
_BINDINGS = 10_000


def csrf_token(session: str) -> str:
    """The CSRF token of the forms of the session whose cookie is ``session``."""
    return hmac.new(session.encode("utf-8", "surrogatepass"), b"teachd csrf", hashlib.sha256).hexdigest()


class Sessions:
    """Open, check and close sessions (module docstring); the calls block on the database (run them in a thread)."""

    def __init__(self, store: Store):
        self.store = store
        self._bound: OrderedDict[str, str | None] = OrderedDict()  # sign-in key id -> the person's key id
        self._lock = Lock()

    def open(self, key: str, lifetime_s: int) -> tuple[str, Principal] | None:
        """A new session of ``key`` lasting ``lifetime_s`` seconds and the key's principal; None for an unknown or
        revoked key."""
        person = self.store.authenticate(key)
        if person is None or person.key_id is None:
            return None
        sign_in = self.store.create_key(person.tenant, SIGN_IN_LABEL + person.key_id, person.scope)
        mine, its = self.store.open_session(key, lifetime_s), self.store.open_session(sign_in.key, lifetime_s)
        if mine is None or its is None:  # the key was revoked meanwhile
            return None
        self._remember(sign_in.info.key_id, person.key_id)
        return f"{mine[0]}{_SEPARATOR}{its[0]}", person

    def principal(self, token: str) -> Principal | None:
        """The principal of a valid session (both halves valid, and bound together); None otherwise."""
        found = self._check(token)
        return None if found is None else found[0]

    def close(self, token: str) -> bool:
        """Sign out: revoke the session's sign-in key. False when the session was not valid (nothing to end)."""
        found = self._check(token)
        if found is None:
            return False
        self.store.revoke_key(found[1])
        return True

    def _check(self, token: str) -> tuple[Principal, str] | None:
        """(the person's principal, the sign-in key's id) of a valid session."""
        mine, separator, its = token.partition(_SEPARATOR)
        if not separator or not mine or not its:
            return None
        person = self.store.authenticate_session(mine)
        if person is None:
            return None
        sign_in = self.store.authenticate_session(its)
        if sign_in is None or sign_in.key_id is None or sign_in.tenant_id != person.tenant_id:
            return None
        if self._person_of(sign_in) != person.key_id:
            return None
        return person, sign_in.key_id

    def _person_of(self, sign_in: Principal) -> str | None:
        """The person's key id that a sign-in key's label names (None: not a sign-in key)."""
        assert sign_in.key_id is not None
        with self._lock:
            if sign_in.key_id in self._bound:
                return self._bound[sign_in.key_id]
        label = next((k.label for k in self.store.list_keys(sign_in.tenant) if k.key_id == sign_in.key_id), None)
        person = label[len(SIGN_IN_LABEL):] if label and label.startswith(SIGN_IN_LABEL) else None
        self._remember(sign_in.key_id, person)
        return person

    def _remember(self, sign_in_id: str, person_id: str | None) -> None:
        with self._lock:
            self._bound[sign_in_id] = person_id
            self._bound.move_to_end(sign_in_id)
            while len(self._bound) > _BINDINGS:
                self._bound.popitem(last=False)
