"""Key scopes: what a key may do (``read`` < ``write`` < ``admin``).

Every key made before this migration keeps what it could do: ``admin``.

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-16
"""

import sqlalchemy as sa
from alembic import op

revision = "0005"
down_revision = "0004"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("api_keys") as batch:
        batch.add_column(sa.Column("scope", sa.String(16), nullable=False, server_default="admin"))


def downgrade() -> None:
    with op.batch_alter_table("api_keys") as batch:
        batch.drop_column("scope")
