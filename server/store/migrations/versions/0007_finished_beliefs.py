"""A cohort's fit reads each finished student's belief as of the moment it finished: on ``students``,
``archived_trials`` (the transcript's length when it was last archived), and ``finished_beliefs``, the belief at
the finish, cached.

A student archived before this migration has no ``archived_trials``: a fit reads it at its whole transcript (it
takes no trials while archived, so that is where it stood when it was archived, unless it was unarchived and taught
since; it is then not finished). No belief is cached: the first fit replays each finished student to its finish.

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-16
"""

import sqlalchemy as sa
from alembic import op

from server.store.types import Id, UTCDateTime

revision = "0007"
down_revision = "0006"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("students") as batch:
        batch.add_column(sa.Column("archived_trials", sa.Integer()))
    op.create_table(
        "finished_beliefs",
        sa.Column("student_pk", Id,
                  sa.ForeignKey("students.id", name="fk_finished_beliefs_student_pk_students"), nullable=False),
        sa.Column("how", sa.String(16), nullable=False),
        sa.Column("trial_count", sa.Integer(), nullable=False),
        sa.Column("decision_seq", sa.Integer(), nullable=False),
        sa.Column("finished_at", UTCDateTime(), nullable=False),
        sa.Column("state", sa.Text(), nullable=False),
        sa.PrimaryKeyConstraint("student_pk", name="pk_finished_beliefs"),
    )


def downgrade() -> None:
    op.drop_table("finished_beliefs")
    with op.batch_alter_table("students") as batch:
        batch.drop_column("archived_trials")
