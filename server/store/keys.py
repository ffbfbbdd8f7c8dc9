"""API keys: ``tdk_<key_id>_<secret>``.

``key_id`` (12 hex digits) is public and indexed, so a key is found without
scanning; ``secret`` (32 random bytes, URL-safe base64) is never stored, only
its sha256, and is compared in constant time. A fast hash is right here: the
secret is random and long, so there is nothing to brute-force that a slow
password hash would protect (unlike a human password).
"""

from __future__ import annotations

import hashlib
import hmac
import secrets

PREFIX = "tdk"


def new_key() -> tuple[str, str, str]:
    """(key_id, secret, the full key to hand out once)."""
    key_id = secrets.token_hex(6)
    secret = secrets.token_urlsafe(32)
    return key_id, secret, f"{PREFIX}_{key_id}_{secret}"


def parse_key(key: str) -> tuple[str, str] | None:
    """(key_id, secret) of a well-formed key, None otherwise."""
    parts = key.split("_", 2)
    if len(parts) != 3 or parts[0] != PREFIX or len(parts[1]) != 12 or not parts[2]:
        return None
    return parts[1], parts[2]


def hash_secret(secret: str) -> str:
    return hashlib.sha256(secret.encode()).hexdigest()


def secret_matches(secret: str, stored_sha256: str) -> bool:
    return hmac.compare_digest(hash_secret(secret), stored_sha256)


# Sessions: a key signs a person in to the dashboard; the browser then holds ``tds_<key_id>_<expires>_<mac>``, never
# the key. The MAC is keyed by the key's stored hash, so every worker on every host checks a session with what it
# reads for the key anyway (no server secret to share), a revoked key ends its sessions at once, and a session
# says when it expires. The cost: whoever can read the ``api_keys`` table can make a session (as they can read
# every transcript there).
SESSION_PREFIX = "tds"


def session_mac(secret_sha256: str, key_id: str, expires: int) -> str:
    return hmac.new(secret_sha256.encode(), f"session:{key_id}:{expires}".encode(), hashlib.sha256).hexdigest()


def new_session(key_id: str, secret_sha256: str, expires: int) -> str:
    return f"{SESSION_PREFIX}_{key_id}_{expires}_{session_mac(secret_sha256, key_id, expires)}"


def parse_session(token: str) -> tuple[str, int, str] | None:
    """(key_id, expires, mac) of a well-formed session token, None otherwise."""
    parts = token.split("_")
    if len(parts) != 4 or parts[0] != SESSION_PREFIX or len(parts[1]) != 12 or not parts[2].isdigit():
        return None
    return parts[1], int(parts[2]), parts[3]
