"""Database tables (SQLAlchemy 2). Migrations in ``migrations/`` create exactly these."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import (
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column


class Base(DeclarativeBase):
    pass


class RobotRow(Base):
    __tablename__ = "robots"
    id: Mapped[str] = mapped_column(String(128), primary_key=True)
    model: Mapped[str] = mapped_column(String(128), default="")
    spec: Mapped[str] = mapped_column(Text)  # RobotSpec as JSON
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))


class JointRow(Base):
    __tablename__ = "joints"
    __table_args__ = (UniqueConstraint("robot_id", "name"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    robot_id: Mapped[str] = mapped_column(ForeignKey("robots.id", ondelete="CASCADE"))
    name: Mapped[str] = mapped_column(String(128))
    chain_index: Mapped[int] = mapped_column(Integer)


class SensorRow(Base):
    __tablename__ = "sensors"
    __table_args__ = (UniqueConstraint("robot_id", "name"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    robot_id: Mapped[str] = mapped_column(ForeignKey("robots.id", ondelete="CASCADE"))
    name: Mapped[str] = mapped_column(String(128))
    link: Mapped[int] = mapped_column(Integer)
    position: Mapped[float] = mapped_column(Float)


class RecordingRow(Base):
    """Recordings by content: the native file's bytes under their SHA-256."""

    __tablename__ = "recordings"
    sha256: Mapped[str] = mapped_column(String(64), primary_key=True)
    size: Mapped[int] = mapped_column(Integer)
    data: Mapped[bytes] = mapped_column(LargeBinary)


class TestRow(Base):
    __tablename__ = "tests"
    __table_args__ = (
        UniqueConstraint("robot_id", "recording_sha256"),
        Index("ix_tests_robot_config", "robot_id", "config_key", "recorded_at"),
    )
    __test__ = False  # not a pytest test class
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    robot_id: Mapped[str] = mapped_column(ForeignKey("robots.id", ondelete="CASCADE"))
    recorded_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    ingested_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    excited_joint: Mapped[str] = mapped_column(String(128))
    posture: Mapped[float] = mapped_column(Float)
    config_key: Mapped[str] = mapped_column(String(64))
    plan: Mapped[str] = mapped_column(Text)  # TestPlan as JSON
    recording_sha256: Mapped[str] = mapped_column(ForeignKey("recordings.sha256"))
    meta: Mapped[str] = mapped_column(Text)  # recording metadata as JSON
    warnings: Mapped[str] = mapped_column(Text)  # JSON list


class SpectrumRow(Base):
    """FRF, HTF and coherence of one sensor in one test (.npy bytes, exact)."""

    __tablename__ = "spectra"
    __table_args__ = (UniqueConstraint("test_id", "sensor_id"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    test_id: Mapped[int] = mapped_column(ForeignKey("tests.id", ondelete="CASCADE"))
    sensor_id: Mapped[int] = mapped_column(ForeignKey("sensors.id", ondelete="CASCADE"))
    form: Mapped[str] = mapped_column(String(16))
    f: Mapped[bytes] = mapped_column(LargeBinary)
    frf: Mapped[bytes] = mapped_column(LargeBinary)
    htf: Mapped[bytes] = mapped_column(LargeBinary)
    coherence: Mapped[bytes] = mapped_column(LargeBinary)
    #: The bands' centres and the sensor's harmonics per unit command (.npy, complex128;
    #: jointscope.signal.harmonics); NULL for tests stored before revision 0007 or whose
    #: command was not the plan's sweep.
    harmonic_f: Mapped[bytes | None] = mapped_column(LargeBinary, nullable=True)
    harmonics: Mapped[bytes | None] = mapped_column(LargeBinary, nullable=True)


class IndicatorRow(Base):
    __tablename__ = "indicators"
    __table_args__ = (
        UniqueConstraint("test_id", "sensor_id", "name"),
        Index("ix_indicators_sensor_name", "sensor_id", "name"),
    )
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    test_id: Mapped[int] = mapped_column(ForeignKey("tests.id", ondelete="CASCADE"))
    sensor_id: Mapped[int] = mapped_column(ForeignKey("sensors.id", ondelete="CASCADE"))
    name: Mapped[str] = mapped_column(String(64))
    value: Mapped[float | None] = mapped_column(Float, nullable=True)


class BaselineRow(Base):
    """A baseline of one robot and test configuration (arrays as .npz bytes)."""

    __tablename__ = "baselines"
    __table_args__ = (Index("ix_baselines_robot_config", "robot_id", "config_key", "id"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    robot_id: Mapped[str] = mapped_column(ForeignKey("robots.id", ondelete="CASCADE"))
    config_key: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    test_ids: Mapped[str] = mapped_column(Text)  # JSON list
    data: Mapped[bytes] = mapped_column(LargeBinary)


class AssessmentRow(Base):
    __tablename__ = "assessments"
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    test_id: Mapped[int] = mapped_column(ForeignKey("tests.id", ondelete="CASCADE"),
                                         unique=True)
    baseline_id: Mapped[int] = mapped_column(ForeignKey("baselines.id", ondelete="CASCADE"))
    level: Mapped[str] = mapped_column(String(1))
    score: Mapped[float] = mapped_column(Float)
    located_joint: Mapped[str | None] = mapped_column(String(128), nullable=True)
    confidence: Mapped[float] = mapped_column(Float)
    worst_sensor: Mapped[str] = mapped_column(String(128))
    to_alarm_days: Mapped[float | None] = mapped_column(Float, nullable=True)
    detail: Mapped[str] = mapped_column(Text)  # JSON: per-sensor scores, jumps, trend


class MaintenanceEventRow(Base):
    """What a person did to a test configuration (migration 0006): set a baseline,
    acknowledged an alert, recorded a repair. The audit log: rows are only added."""

    __tablename__ = "maintenance_events"
    __table_args__ = (Index("ix_maintenance_events_robot", "robot_id", "config_key", "id"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    robot_id: Mapped[str] = mapped_column(ForeignKey("robots.id", ondelete="CASCADE"))
    config_key: Mapped[str] = mapped_column(String(64))
    kind: Mapped[str] = mapped_column(String(16))  # baseline, acknowledged, repaired
    at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    by: Mapped[str] = mapped_column(String(200))
    note: Mapped[str] = mapped_column(Text, default="")
    tests: Mapped[str] = mapped_column(Text, default="[]")  # JSON list of test ids
    level: Mapped[str | None] = mapped_column(String(1), nullable=True)
    baseline_id: Mapped[int | None] = mapped_column(Integer, nullable=True)
