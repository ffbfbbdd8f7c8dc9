"""``trials.assignment_seq``: the seq of the assignment a client ran a trial under (the engine's rule 7).

Null for every trial stored before: those are judged against the assignment in force when they arrived, as
they were, so their students replay unchanged.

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


def downgrade() -> None:
    with op.batch_alter_table("trials") as batch:
        batch.drop_column("assignment_seq")
