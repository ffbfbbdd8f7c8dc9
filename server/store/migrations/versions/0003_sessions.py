"""Sessions: ``trials.session_id``, the session (a lab's run of trials) the client says a trial belongs to.

Null for trials stored before, and for clients without sessions. The index
serves the per-session summaries and a trial's position within its session.

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-16
"""

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("trials") as batch:
        batch.add_column(sa.Column("session_id", sa.String(128), nullable=True))
    op.create_index("ix_trials_student_session", "trials", ["student_pk", "session_id", "seq"])


def downgrade() -> None:
    op.drop_index("ix_trials_student_session", table_name="trials")
    with op.batch_alter_table("trials") as batch:
        batch.drop_column("session_id")
