"""Initial schema: tenants, API keys, students, their snapshots, trials and decisions.

Revision ID: 0001
Revises:
Create Date: 2026-12-13
"""

import sqlalchemy as sa
from alembic import op

from server.store.types import Id, UTCDateTime

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "tenants",
        sa.Column("id", Id, nullable=False),
        sa.Column("name", sa.String(64), nullable=False),
        sa.Column("created_at", UTCDateTime(), nullable=False),
        sa.PrimaryKeyConstraint("id", name="pk_tenants"),
        sa.UniqueConstraint("name", name="uq_tenants_name"),
    )
    op.create_table(
        "api_keys",
        sa.Column("id", Id, nullable=False),
        sa.Column("key_id", sa.String(32), nullable=False),
        sa.Column("tenant_id", Id, nullable=False),
        sa.Column("secret_sha256", sa.String(64), nullable=False),
        sa.Column("label", sa.String(128)),
        sa.Column("created_at", UTCDateTime(), nullable=False),
        sa.Column("revoked_at", UTCDateTime()),
        sa.PrimaryKeyConstraint("id", name="pk_api_keys"),
        sa.UniqueConstraint("key_id", name="uq_api_keys_key_id"),
        sa.ForeignKeyConstraint(["tenant_id"], ["tenants.id"], name="fk_api_keys_tenant_id_tenants"),
    )
    op.create_index("ix_api_keys_tenant_id", "api_keys", ["tenant_id"])
    op.create_table(
        "students",
        sa.Column("id", Id, nullable=False),
        sa.Column("tenant_id", Id, nullable=False),
        sa.Column("student_id", sa.String(128), nullable=False),
        sa.Column("config", sa.JSON(), nullable=False),
        sa.Column("config_sha256", sa.String(64), nullable=False),
        sa.Column("metadata", sa.JSON(), nullable=False),
        sa.Column("created_at", UTCDateTime(), nullable=False),
        sa.Column("archived_at", UTCDateTime()),
        sa.PrimaryKeyConstraint("id", name="pk_students"),
        sa.UniqueConstraint("tenant_id", "student_id", name="uq_students_tenant_id_student_id"),
        sa.ForeignKeyConstraint(["tenant_id"], ["tenants.id"], name="fk_students_tenant_id_tenants"),
    )
    op.create_index("ix_students_tenant_archived", "students", ["tenant_id", "archived_at"])
    op.create_table(
        "student_states",
        sa.Column("student_pk", Id, nullable=False),
        sa.Column("version", sa.BigInteger(), nullable=False),
        sa.Column("state", sa.Text(), nullable=False),
        sa.Column("level", sa.Integer(), nullable=False),
        sa.Column("decision_seq", sa.Integer(), nullable=False),
        sa.Column("trial_count", sa.Integer(), nullable=False),
        sa.Column("graduated", sa.Boolean(), nullable=False),
        sa.Column("updated_at", UTCDateTime(), nullable=False),
        sa.PrimaryKeyConstraint("student_pk", name="pk_student_states"),
        sa.ForeignKeyConstraint(["student_pk"], ["students.id"], name="fk_student_states_student_pk_students"),
    )
    op.create_table(
        "trials",
        sa.Column("id", Id, nullable=False),
        sa.Column("student_pk", Id, nullable=False),
        sa.Column("seq", sa.Integer(), nullable=False),
        sa.Column("trial_id", sa.String(128), nullable=False),
        sa.Column("body_sha256", sa.String(64), nullable=False),
        sa.Column("level", sa.Integer(), nullable=False),
        sa.Column("difficulty", sa.Float()),
        sa.Column("outcome", sa.String(16), nullable=False),
        sa.Column("verdict", sa.String(16), nullable=False),
        sa.Column("assigned_level", sa.Integer(), nullable=False),
        sa.Column("started_at", UTCDateTime()),
        sa.Column("ended_at", UTCDateTime()),
        sa.Column("response_time_s", sa.Float()),
        sa.Column("rig_id", sa.String(128)),
        sa.Column("params", sa.JSON()),
        sa.Column("received_at", UTCDateTime(), nullable=False),
        sa.PrimaryKeyConstraint("id", name="pk_trials"),
        sa.UniqueConstraint("student_pk", "trial_id", name="uq_trials_student_pk_trial_id"),
        sa.UniqueConstraint("student_pk", "seq", name="uq_trials_student_pk_seq"),
        sa.ForeignKeyConstraint(["student_pk"], ["students.id"], name="fk_trials_student_pk_students"),
    )
    op.create_table(
        "decisions",
        sa.Column("id", Id, nullable=False),
        sa.Column("student_pk", Id, nullable=False),
        sa.Column("seq", sa.Integer(), nullable=False),
        sa.Column("action", sa.String(16), nullable=False),
        sa.Column("level", sa.Integer(), nullable=False),
        sa.Column("previous_level", sa.Integer(), nullable=False),
        sa.Column("estimate", sa.JSON(), nullable=False),
        sa.Column("graduated", sa.Boolean(), nullable=False),
        sa.Column("trial_count", sa.Integer(), nullable=False),
        sa.Column("reason", sa.Text()),
        sa.Column("difficulty", sa.Float()),
        sa.Column("increment", sa.Float()),
        sa.Column("request_id", sa.String(128)),
        sa.Column("created_at", UTCDateTime(), nullable=False),
        sa.PrimaryKeyConstraint("id", name="pk_decisions"),
        sa.UniqueConstraint("student_pk", "seq", name="uq_decisions_student_pk_seq"),
        sa.UniqueConstraint("student_pk", "request_id", name="uq_decisions_student_pk_request_id"),
        sa.ForeignKeyConstraint(["student_pk"], ["students.id"], name="fk_decisions_student_pk_students"),
    )


def downgrade() -> None:
    for table in ("decisions", "trials", "student_states", "students", "api_keys", "tenants"):
        op.drop_table(table)
