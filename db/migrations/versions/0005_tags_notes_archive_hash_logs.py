"""tags, notes and archiving of runs and experiments; drive content hashes; per-attempt job logs

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-16
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

from db import revisions

revision = "0005"
down_revision = "0004"
branch_labels = None
depends_on = None

_TAGGED = ("experiments", "runs")


def upgrade() -> None:
    # Plain ADD COLUMN (no batch rebuild): `runs` keeps its revision triggers.
    for table in _TAGGED:
        op.add_column(table, sa.Column("tags", sa.JSON(), nullable=False, server_default="[]"))
        op.add_column(table, sa.Column("note", sa.Text(), nullable=False, server_default=""))
        op.add_column(table, sa.Column("archived_at", sa.DateTime(), nullable=True))
    op.add_column("drives", sa.Column("content_sha256", sa.String(length=64), nullable=True))
    op.create_index("ix_drives_content_sha256", "drives", ["content_sha256"], unique=False)
    # A GP fit or an evaluation exists from the moment it is queued (the API answers its id
    # at once); its status follows its job, and the fitted parts are filled in when it ends.
    for table in ("gp_fits", "evaluations"):
        op.add_column(
            table,
            sa.Column("status", sa.String(length=16), nullable=False, server_default="succeeded"),
        )
    with op.batch_alter_table("gp_fits") as batch_op:
        batch_op.alter_column("layout_id", existing_type=sa.Integer(), nullable=True)
        batch_op.alter_column("track_length_m", existing_type=sa.Float(), nullable=True)
        batch_op.alter_column("d_model", existing_type=sa.LargeBinary(), nullable=True)
        batch_op.alter_column("v_model", existing_type=sa.LargeBinary(), nullable=True)
    op.create_table(
        "job_logs",
        sa.Column("job_id", sa.Integer(), nullable=False),
        sa.Column("attempt", sa.Integer(), nullable=False),
        sa.Column("worker_id", sa.String(length=128), nullable=True),
        sa.Column("outcome", sa.String(length=16), nullable=False),
        sa.Column("text", sa.Text(), nullable=False),
        sa.Column("ended_at", sa.DateTime(), nullable=False),
        sa.ForeignKeyConstraint(["job_id"], ["jobs.id"], ondelete="CASCADE"),
        sa.PrimaryKeyConstraint("job_id", "attempt"),
    )


def downgrade() -> None:
    op.drop_table("job_logs")
    op.execute("DELETE FROM gp_fits WHERE d_model IS NULL")
    with op.batch_alter_table("gp_fits") as batch_op:
        batch_op.alter_column("v_model", existing_type=sa.LargeBinary(), nullable=False)
        batch_op.alter_column("d_model", existing_type=sa.LargeBinary(), nullable=False)
        batch_op.alter_column("track_length_m", existing_type=sa.Float(), nullable=False)
        batch_op.alter_column("layout_id", existing_type=sa.Integer(), nullable=False)
        batch_op.drop_column("status")
    with op.batch_alter_table("evaluations") as batch_op:
        batch_op.drop_column("status")
    op.drop_index("ix_drives_content_sha256", table_name="drives")
    with op.batch_alter_table("drives") as batch_op:
        batch_op.drop_column("content_sha256")
    for table in _TAGGED:
        with op.batch_alter_table(table) as batch_op:
            batch_op.drop_column("archived_at")
            batch_op.drop_column("note")
            batch_op.drop_column("tags")
    if op.get_bind().dialect.name == "sqlite":
        # The rebuild of `runs` dropped its revision triggers.
        revisions.create_triggers(op.execute)
