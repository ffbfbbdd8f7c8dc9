"""``trials.assignment_seq``: the seq of the assignment a client ran a trial under (the engine's rule 7);
``assignment_local``: that assignment was decided by the client's own engine (a rig teaching through an outage);
``local_decision_seq`` / ``local_decision_level``: the client's engine decided after this trial.

Null (false) for every trial stored before: those are judged against the assignment in force when they arrived,
as they were, so their students replay unchanged.

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-24
"""

import sqlalchemy as sa
from alembic import op

revision = "0008"
down_revision = "0007"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("trials") as batch:
        batch.add_column(sa.Column("assignment_seq", sa.Integer()))
        batch.add_column(sa.Column("assignment_local", sa.Boolean(), nullable=False, server_default=sa.false()))
        batch.add_column(sa.Column("local_decision_seq", sa.Integer()))
        batch.add_column(sa.Column("local_decision_level", sa.Integer()))


def downgrade() -> None:
    with op.batch_alter_table("trials") as batch:
        for column in ("local_decision_level", "local_decision_seq", "assignment_local", "assignment_seq"):
            batch.drop_column(column)
