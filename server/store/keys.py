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
