"""Tenants and their API keys (a part of ``Store``)."""

from __future__ import annotations

import hmac
import logging
from datetime import UTC, datetime

from sqlalchemy import Connection, func, insert, select, update

from . import keys as keyring
from .core import StoreCore
from .errors import InvalidInput, NotFound
from .models import ApiKey, Tenant
from .records import SCOPES, CreatedKey, KeyInfo, Principal

log = logging.getLogger(__name__)


def now() -> datetime:
    return datetime.now(UTC)


class Tenants(StoreCore):
    def ensure_tenant(self, name: str) -> int:
        """The tenant's id, creating it if new."""
        if not name or len(name) > 64:
            raise InvalidInput("a tenant name has 1 to 64 characters")
        return self.write(lambda conn: tenant_id(conn, name, create=True))

    def create_key(self, tenant: str, label: str | None = None, scope: str = "admin") -> CreatedKey:
        """A new key for ``tenant`` (created if new) with ``scope`` (``SCOPES``). The full key is in the result
        only."""
        if scope not in SCOPES:
            raise InvalidInput(f"no scope {scope!r}; a key's scope is one of {', '.join(SCOPES)}")
        key_id, secret, full = keyring.new_key()
        created = now()

        def tx(conn: Connection) -> None:
            tid = tenant_id(conn, tenant, create=True)
            conn.execute(insert(ApiKey).values(key_id=key_id, tenant_id=tid, secret_sha256=keyring.hash_secret(secret),
                                               label=label, created_at=created, scope=scope))
        self.write(tx)
        log.info("key created", extra={"key_id": key_id, "tenant": tenant})
        return CreatedKey(key=full, info=KeyInfo(key_id, tenant, label, created, None, scope))

    def list_keys(self, tenant: str | None = None) -> list[KeyInfo]:
        q = (select(ApiKey.key_id, Tenant.name, ApiKey.label, ApiKey.created_at, ApiKey.revoked_at, ApiKey.scope)
             .join(Tenant, Tenant.id == ApiKey.tenant_id).order_by(ApiKey.id))
        if tenant is not None:
            q = q.where(Tenant.name == tenant)
        with self.guard(), self.db.read() as conn:
            return [KeyInfo(*row) for row in conn.execute(q)]

    def revoke_key(self, key_id: str) -> KeyInfo:
        def tx(conn: Connection) -> None:
            row = conn.execute(select(ApiKey.id, ApiKey.revoked_at).where(ApiKey.key_id == key_id)).first()
            if row is None:
                raise NotFound(f"no key {key_id!r}; `teachd keys list` shows them")
            if row.revoked_at is None:
                conn.execute(update(ApiKey).where(ApiKey.id == row.id).values(revoked_at=now()))
        self.write(tx)
        log.info("key revoked", extra={"key_id": key_id})
        return next(k for k in self.list_keys() if k.key_id == key_id)

    def authenticate(self, key: str) -> Principal | None:
        """The principal of a valid, unrevoked key; None for anything else (never says which)."""
        parsed = keyring.parse_key(key)
        if parsed is None:
            return None
        key_id, secret = parsed
        row = self._key_row(key_id)
        if row is None or row.revoked_at is not None or not keyring.secret_matches(secret, row.secret_sha256):
            return None
        return Principal(tenant_id=row.tenant_id, tenant=row.name, key_id=key_id, scope=row.scope)

    def open_session(self, key: str, lifetime_s: int) -> tuple[str, Principal] | None:
        """A session token for a valid key, expiring in ``lifetime_s`` seconds (``keys.new_session``), with the
        key's principal; None for an unknown or revoked key."""
        principal = self.authenticate(key)
        if principal is None or principal.key_id is None:
            return None
        row = self._key_row(principal.key_id)
        expires = int(now().timestamp()) + lifetime_s
        return keyring.new_session(principal.key_id, row.secret_sha256, expires), principal

    def authenticate_session(self, token: str) -> Principal | None:
        """The principal of an unexpired session of an unrevoked key; None for anything else."""
        parsed = keyring.parse_session(token)
        if parsed is None:
            return None
        key_id, expires, mac = parsed
        if expires <= now().timestamp():
            return None
        row = self._key_row(key_id)
        if row is None or row.revoked_at is not None or not hmac.compare_digest(
                keyring.session_mac(row.secret_sha256, key_id, expires), mac):
            return None
        return Principal(tenant_id=row.tenant_id, tenant=row.name, key_id=key_id, scope=row.scope)

    def _key_row(self, key_id: str):
        q = (select(ApiKey.secret_sha256, ApiKey.revoked_at, ApiKey.tenant_id, ApiKey.scope, Tenant.name)
             .join(Tenant, Tenant.id == ApiKey.tenant_id).where(ApiKey.key_id == key_id))
        with self.guard(), self.db.read() as conn:
            return conn.execute(q).first()

    def revocations(self) -> int:
        """How many keys were ever revoked: a generation number of revocation, since a key is never deleted
        and a revocation never undone (a revoke of a revoked key changes nothing). A worker that saw this
        number change must check its cached keys again (``api.auth``)."""
        with self.guard(), self.db.read() as conn:
            return conn.execute(select(func.count(ApiKey.revoked_at))).scalar_one()

    def find_tenant(self, name: str) -> int:
        """The tenant's id; ``NotFound`` when there is none of that name."""
        with self.guard(), self.db.read() as conn:
            return tenant_id(conn, name, create=False)

    def tenant_name(self, tenant_id: int) -> str:
        with self.guard(), self.db.read() as conn:
            return conn.execute(select(Tenant.name).where(Tenant.id == tenant_id)).scalar_one()


def tenant_id(conn: Connection, name: str, create: bool) -> int:
    tid = conn.execute(select(Tenant.id).where(Tenant.name == name)).scalar()
    if tid is None:
        if not create:
            raise NotFound(f"no tenant {name!r}")
        tid = conn.execute(insert(Tenant).values(name=name, created_at=now()).returning(Tenant.id)).scalar_one()
    return tid
