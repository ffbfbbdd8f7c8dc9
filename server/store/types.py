"""Column types shared by the models and the migrations (so an old migration never changes with the models)."""

from __future__ import annotations

from datetime import UTC, datetime

from sqlalchemy import BigInteger, DateTime, Integer, TypeDecorator

# SQLite only makes INTEGER PRIMARY KEY an alias of the rowid (autoincrementing); BIGINT would not be.
Id = BigInteger().with_variant(Integer(), "sqlite")



class UTCDateTime(TypeDecorator):
    """An aware UTC datetime on every backend (SQLite stores naive text; this restores the zone)."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect) -> datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            value = value.replace(tzinfo=UTC)
        value = value.astimezone(UTC)
        return value.replace(tzinfo=None) if dialect.name == "sqlite" else value

    def process_result_value(self, value: datetime | None, dialect) -> datetime | None:
        if value is None:
            return None
        return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)
