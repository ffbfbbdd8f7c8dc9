"""Decisions off the write lock: trials are durable before the teacher judges them.

``student_states.appended`` (the transcript's length; trials after
``trial_count`` await the teacher), ``trials.verdict`` and
``trials.assigned_level`` nullable (null while a trial awaits the teacher), and
``trials.block_end`` (a block end the client marked after this trial).

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-16
"""

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("student_states") as batch:
        batch.add_column(sa.Column("appended", sa.Integer(), nullable=False, server_default="0"))
    op.execute("UPDATE student_states SET appended = trial_count")
    with op.batch_alter_table("trials") as batch:
        batch.alter_column("verdict", existing_type=sa.String(16), nullable=True)
        batch.alter_column("assigned_level", existing_type=sa.Integer(), nullable=True)
        batch.add_column(sa.Column("block_end", sa.Boolean(), nullable=False, server_default=sa.false()))


def downgrade() -> None:
    with op.batch_alter_table("trials") as batch:
        batch.drop_column("block_end")
        batch.alter_column("assigned_level", existing_type=sa.Integer(), nullable=False)
        batch.alter_column("verdict", existing_type=sa.String(16), nullable=False)
    with op.batch_alter_table("student_states") as batch:
        batch.drop_column("appended")
