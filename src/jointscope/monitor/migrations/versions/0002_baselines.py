"""Baselines and assessments.

Revision ID: 0002
Revises: 0001
"""

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "baselines",
        sa.Column("id", sa.Integer(), primary_key=True, autoincrement=True),
        sa.Column("robot_id", sa.String(128), sa.ForeignKey("robots.id", ondelete="CASCADE"),
                  nullable=False),
        sa.Column("config_key", sa.String(64), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("test_ids", sa.Text(), nullable=False),
        sa.Column("data", sa.LargeBinary(), nullable=False),
    )
    op.create_index("ix_baselines_robot_config", "baselines", ["robot_id", "config_key", "id"])
    op.create_table(
        "assessments",
        sa.Column("id", sa.Integer(), primary_key=True, autoincrement=True),
        sa.Column("test_id", sa.Integer(), sa.ForeignKey("tests.id", ondelete="CASCADE"),
                  nullable=False, unique=True),
        sa.Column("baseline_id", sa.Integer(),
                  sa.ForeignKey("baselines.id", ondelete="CASCADE"), nullable=False),
        sa.Column("level", sa.String(1), nullable=False),
        sa.Column("score", sa.Float(), nullable=False),
        sa.Column("located_joint", sa.String(128), nullable=True),
        sa.Column("confidence", sa.Float(), nullable=False),
        sa.Column("worst_sensor", sa.String(128), nullable=False),
        sa.Column("to_alarm_days", sa.Float(), nullable=True),
        sa.Column("detail", sa.Text(), nullable=False),
    )


def downgrade() -> None:
    op.drop_table("assessments")
    op.drop_index("ix_baselines_robot_config", "baselines")
    op.drop_table("baselines")
