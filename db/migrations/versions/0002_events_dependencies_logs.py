"""live-update events, job dependencies and job log tails

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-13
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "events",
        sa.Column("id", sa.Integer(), autoincrement=True, nullable=False),
        sa.Column("topic", sa.String(length=16), nullable=False),
        sa.Column("job_id", sa.Integer(), nullable=True),
        sa.Column("run_id", sa.Integer(), nullable=True),
        sa.Column("data", sa.JSON(), nullable=False),
        sa.Column("created_at", sa.DateTime(), nullable=False),
        sa.PrimaryKeyConstraint("id"),
        sqlite_autoincrement=True,
    )
    with op.batch_alter_table("events", schema=None) as batch_op:
        batch_op.create_index("ix_events_job", ["job_id", "id"], unique=False)
        batch_op.create_index("ix_events_run", ["run_id", "id"], unique=False)

    with op.batch_alter_table("jobs", schema=None) as batch_op:
        # Existing jobs get an empty log rather than NULL.
        batch_op.add_column(sa.Column("log_tail", sa.Text(), nullable=False, server_default=""))
        batch_op.add_column(sa.Column("after_job_id", sa.Integer(), nullable=True))
        batch_op.create_foreign_key(
            "fk_jobs_after_job_id_jobs", "jobs", ["after_job_id"], ["id"], ondelete="SET NULL"
        )


def downgrade() -> None:
    with op.batch_alter_table("jobs", schema=None) as batch_op:
        batch_op.drop_constraint("fk_jobs_after_job_id_jobs", type_="foreignkey")
        batch_op.drop_column("after_job_id")
        batch_op.drop_column("log_tail")
    with op.batch_alter_table("events", schema=None) as batch_op:
        batch_op.drop_index("ix_events_run")
        batch_op.drop_index("ix_events_job")
    op.drop_table("events")
