"""Dashboard: the maintenance events and audit log — baselines set, alerts acknowledged,
repairs recorded (jointscope.monitor.schema.MaintenanceEventRow).

Revision ID: 0006
Revises: 0005
"""

import sqlalchemy as sa
from alembic import op

revision = "0006"
down_revision = "0005"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "maintenance_events",
        sa.Column("id", sa.Integer(), primary_key=True, autoincrement=True),
        sa.Column("robot_id", sa.String(128), sa.ForeignKey("robots.id", ondelete="CASCADE"),
                  nullable=False),
        sa.Column("config_key", sa.String(64), nullable=False),
        sa.Column("kind", sa.String(16), nullable=False),
        sa.Column("at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("by", sa.String(200), nullable=False),
        sa.Column("note", sa.Text(), nullable=False),
        sa.Column("tests", sa.Text(), nullable=False),
        sa.Column("level", sa.String(1), nullable=True),
        sa.Column("baseline_id", sa.Integer(), nullable=True),
    )
    op.create_index("ix_maintenance_events_robot", "maintenance_events",
                    ["robot_id", "config_key", "id"])


def downgrade() -> None:
    op.drop_index("ix_maintenance_events_robot", "maintenance_events")
    op.drop_table("maintenance_events")
