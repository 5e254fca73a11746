"""Predictive maintenance: the store of tests (and, next, baselines, limits and assessments).

Needs the ``db`` extra (SQLAlchemy, Alembic, psycopg).
"""
