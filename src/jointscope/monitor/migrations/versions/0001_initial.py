"""Initial schema: robots, joints, sensors, recordings, tests, spectra, indicators.

Revision ID: 0001
Revises:
"""

import sqlalchemy as sa
from alembic import op

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "robots",
        sa.Column("id", sa.String(128), primary_key=True),
        sa.Column("model", sa.String(128), nullable=False),
        sa.Column("spec", sa.Text(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
    )
    op.create_table(
        "joints",
        sa.Column("id", sa.Integer(), primary_key=True, autoincrement=True),
        sa.Column("robot_id", sa.String(128),
                  sa.ForeignKey("robots.id", ondelete="CASCADE"), nullable=False),
        sa.Column("name", sa.String(128), nullable=False),
        sa.Column("chain_index", sa.Integer(), nullable=False),
        sa.UniqueConstraint("robot_id", "name"),
    )
    op.create_table(
        "sensors",
        sa.Column("id", sa.Integer(), primary_key=True, autoincrement=True),
        sa.Column("robot_id", sa.String(128),
                  sa.ForeignKey("robots.id", ondelete="CASCADE"), nullable=False),
        sa.Column("name", sa.String(128), nullable=False),
        sa.Column("link", sa.Integer(), nullable=False),
        sa.Column("position", sa.Float(), nullable=False),
        sa.UniqueConstraint("robot_id", "name"),
    )
    op.create_table(
        "recordings",
        sa.Column("sha256", sa.String(64), primary_key=True),
        sa.Column("size", sa.Integer(), nullable=False),
        sa.Column("data", sa.LargeBinary(), nullable=False),
    )
    op.create_table(
        "tests",
        sa.Column("id", sa.Integer(), primary_key=True, autoincrement=True),
        sa.Column("robot_id", sa.String(128),
                  sa.ForeignKey("robots.id", ondelete="CASCADE"), nullable=False),
        sa.Column("recorded_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("ingested_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("excited_joint", sa.String(128), nullable=False),
        sa.Column("posture", sa.Float(), nullable=False),
        sa.Column("config_key", sa.String(64), nullable=False),
        sa.Column("plan", sa.Text(), nullable=False),
        sa.Column("recording_sha256", sa.String(64), sa.ForeignKey("recordings.sha256"),
                  nullable=False),
        sa.Column("meta", sa.Text(), nullable=False),
        sa.Column("warnings", sa.Text(), nullable=False),
        sa.UniqueConstraint("robot_id", "recording_sha256"),
    )
    op.create_index("ix_tests_robot_config", "tests", ["robot_id", "config_key", "recorded_at"])
    op.create_table(
        "spectra",
        sa.Column("id", sa.Integer(), primary_key=True, autoincrement=True),
        sa.Column("test_id", sa.Integer(), sa.ForeignKey("tests.id", ondelete="CASCADE"),
                  nullable=False),
        sa.Column("sensor_id", sa.Integer(), sa.ForeignKey("sensors.id", ondelete="CASCADE"),
                  nullable=False),
        sa.Column("form", sa.String(16), nullable=False),
        sa.Column("f", sa.LargeBinary(), nullable=False),
        sa.Column("frf", sa.LargeBinary(), nullable=False),
        sa.Column("htf", sa.LargeBinary(), nullable=False),
        sa.Column("coherence", sa.LargeBinary(), nullable=False),
        sa.UniqueConstraint("test_id", "sensor_id"),
    )
    op.create_table(
        "indicators",
        sa.Column("id", sa.Integer(), primary_key=True, autoincrement=True),
        sa.Column("test_id", sa.Integer(), sa.ForeignKey("tests.id", ondelete="CASCADE"),
                  nullable=False),
        sa.Column("sensor_id", sa.Integer(), sa.ForeignKey("sensors.id", ondelete="CASCADE"),
                  nullable=False),
        sa.Column("name", sa.String(64), nullable=False),
        sa.Column("value", sa.Float(), nullable=True),
        sa.UniqueConstraint("test_id", "sensor_id", "name"),
    )
    op.create_index("ix_indicators_sensor_name", "indicators", ["sensor_id", "name"])


def downgrade() -> None:
    op.drop_index("ix_indicators_sensor_name", "indicators")
    op.drop_table("indicators")
    op.drop_table("spectra")
    op.drop_index("ix_tests_robot_config", "tests")
    op.drop_table("tests")
    op.drop_table("recordings")
    op.drop_table("sensors")
    op.drop_table("joints")
    op.drop_table("robots")
