"""Harmonics: each spectrum row keeps its sensor's sweep harmonics for the model-free kind
rule (jointscope.monitor.kind.harmonic_kind); NULL in rows stored before.

Revision ID: 0007
Revises: 0006
"""

import sqlalchemy as sa
from alembic import op

revision = "0007"
down_revision = "0006"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("spectra") as batch:
        batch.add_column(sa.Column("harmonic_f", sa.LargeBinary(), nullable=True))
        batch.add_column(sa.Column("harmonics", sa.LargeBinary(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("spectra") as batch:
        batch.drop_column("harmonics")
        batch.drop_column("harmonic_f")
