"""Cohorts (issue 16): ``cohorts``, ``cohort_priors`` (a cohort's learned prior, one row per version) and, on
``students``, ``cohort_id`` and ``prior_version``.

Every student stored before this migration belongs to no cohort (both null).

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-16
"""

import sqlalchemy as sa
from alembic import op

from server.store.types import Id, UTCDateTime

revision = "0006"
down_revision = "0005"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "cohorts",
        sa.Column("id", Id, primary_key=True),
        sa.Column("tenant_id", Id, sa.ForeignKey("tenants.id", name="fk_cohorts_tenant_id_tenants"), nullable=False),
        sa.Column("cohort_id", sa.String(128), nullable=False),
        sa.Column("config", sa.JSON(), nullable=False),
        sa.Column("refit_every", sa.Integer(), nullable=False),
        sa.Column("metadata", sa.JSON(), nullable=False),
        sa.Column("created_at", UTCDateTime(), nullable=False),
        sa.Column("archived_at", UTCDateTime()),
        sa.Column("unarchived_at", UTCDateTime()),
        sa.PrimaryKeyConstraint("id", name="pk_cohorts"),
        sa.UniqueConstraint("tenant_id", "cohort_id", name="uq_cohorts_tenant_id_cohort_id"),
    )
    op.create_table(
        "cohort_priors",
        sa.Column("id", Id, primary_key=True),
        sa.Column("cohort_pk", Id, sa.ForeignKey("cohorts.id", name="fk_cohort_priors_cohort_pk_cohorts"),
                  nullable=False),
        sa.Column("version", sa.Integer(), nullable=False),
        sa.Column("prior", sa.JSON(), nullable=False),
        sa.Column("fit_on", sa.JSON(), nullable=False),
        sa.Column("fitted_at", UTCDateTime(), nullable=False),
        sa.Column("trigger", sa.String(128), nullable=False),
        sa.PrimaryKeyConstraint("id", name="pk_cohort_priors"),
        sa.UniqueConstraint("cohort_pk", "version", name="uq_cohort_priors_cohort_pk_version"),
    )
    with op.batch_alter_table("students") as batch:
        batch.add_column(sa.Column("cohort_id", sa.String(128)))
        batch.add_column(sa.Column("prior_version", sa.Integer()))
    op.create_index("ix_students_tenant_cohort", "students", ["tenant_id", "cohort_id"])


def downgrade() -> None:
    op.drop_index("ix_students_tenant_cohort", "students")
    with op.batch_alter_table("students") as batch:
        batch.drop_column("prior_version")
        batch.drop_column("cohort_id")
    op.drop_table("cohort_priors")
    op.drop_table("cohorts")
