"""Corrections with an audit trail: void a trial, supersede the decisions it recomputes, unarchive a student.

``trials.voided_at`` / ``void_reason`` / ``voided_by``; ``decisions.superseded_at`` / ``superseded_by`` /
``recomputed_by``, and ``seq`` unique among the current decisions only (a partial unique index in place of the
unique constraint: a recomputed decision takes the seq of the one it supersedes); ``students.last_archived_at``
and ``unarchived_at``.

Self-contained (it touches no column another revision adds); it follows 0003 (sessions), merged beside it.


Revision ID: 0004
Revises: 0003
Create Date: 2026-12-16
"""

import sqlalchemy as sa
from alembic import op

from server.store.types import UTCDateTime

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None

CURRENT = sa.text("superseded_at IS NULL")


def upgrade() -> None:
    with op.batch_alter_table("trials") as batch:
        batch.add_column(sa.Column("voided_at", UTCDateTime()))
        batch.add_column(sa.Column("void_reason", sa.Text()))
        batch.add_column(sa.Column("voided_by", sa.String(128)))
    with op.batch_alter_table("decisions") as batch:
        batch.add_column(sa.Column("superseded_at", UTCDateTime()))
        batch.add_column(sa.Column("superseded_by", sa.String(128)))
        batch.add_column(sa.Column("recomputed_by", sa.String(128)))
        batch.drop_constraint("uq_decisions_student_pk_seq", type_="unique")
    op.create_index("uq_decisions_current_seq", "decisions", ["student_pk", "seq"], unique=True,
                    sqlite_where=CURRENT, postgresql_where=CURRENT)
    with op.batch_alter_table("students") as batch:
        batch.add_column(sa.Column("last_archived_at", UTCDateTime()))
        batch.add_column(sa.Column("unarchived_at", UTCDateTime()))
    op.execute("UPDATE students SET last_archived_at = archived_at")


def downgrade() -> None:
    with op.batch_alter_table("students") as batch:
        batch.drop_column("unarchived_at")
        batch.drop_column("last_archived_at")
    op.drop_index("uq_decisions_current_seq", "decisions")
    with op.batch_alter_table("decisions") as batch:
        batch.create_unique_constraint("uq_decisions_student_pk_seq", ["student_pk", "seq"])
        batch.drop_column("recomputed_by")
        batch.drop_column("superseded_by")
        batch.drop_column("superseded_at")
    with op.batch_alter_table("trials") as batch:
        batch.drop_column("voided_by")
        batch.drop_column("void_reason")
        batch.drop_column("voided_at")
