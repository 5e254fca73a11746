"""What a deployment of the fleet service sets: database, broker, upload directory, limits,
alert channels and the rules of who is told what.

One frozen :class:`ServerConfig` is handed to the application, the in-process worker and the
Celery workers, so every process of a deployment reads the same settings. Secrets (the
webhook key, the SMTP password) come from the environment, never from a command line, where
``ps`` shows them, nor from the alert rules file, which is shown to colleagues.
"""

from __future__ import annotations

import fnmatch
import os
from dataclasses import dataclass, field
from pathlib import Path

from jointscope.errors import ConfigError
from jointscope.monitor.store import masked_url

#: Where the HTTP API lives on a server.
API_PREFIX = "/api/v1"
#: Default largest accepted upload [bytes]; a test recording is typically 0.1-10 MB.
DEFAULT_MAX_UPLOAD = 64 * 1024 * 1024


#: The condition levels, as the engine names them (monitor.assess.LEVELS).
_LEVELS = ("O", "S", "H", "E")
#: Alert channels: the webhook and MQTT broker of the deployment, and e-mail through [smtp].
ALERT_CHANNELS = ("webhook", "mqtt", "email")


@dataclass(frozen=True)
class SmtpSettings:
    """The mail server e-mail alerts go through (table ``[smtp]`` of the alert rules).

    Attributes
    ----------
    host : str
    port : int
        25 (plain or STARTTLS), 587 (submission, STARTTLS) or 465 (``ssl = true``).
    sender : str
        The From address.
    starttls : bool
        Upgrade the connection with STARTTLS before sending (and before logging in).
    ssl : bool
        Connect over TLS from the start (port 465).
    username : str or None
        Log in as this user; the password is ``JOINTSCOPE_SMTP_PASSWORD`` (never in the file).
    timeout : float
        Seconds to wait for the server before the attempt counts as failed (retried later).
    """

    host: str
    sender: str
    port: int = 25
    starttls: bool = False
    ssl: bool = False
    username: str | None = None
    timeout: float = 10.0
    #: From ``JOINTSCOPE_SMTP_PASSWORD`` only (set by :meth:`AlertRules.from_toml`).
    password: str | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not self.host:
            raise ConfigError("alert rules key 'smtp.host' must name the mail server")
        if "@" not in self.sender:
            raise ConfigError(f"alert rules key 'smtp.sender' must be an e-mail address, got "
                              f"{self.sender!r}")
        if not 0 < self.port < 65536:
            raise ConfigError(f"alert rules key 'smtp.port' must be 1-65535, got {self.port}")
        if self.starttls and self.ssl:
            raise ConfigError("alert rules [smtp]: set starttls or ssl, not both")
        if not self.timeout > 0:
            raise ConfigError("alert rules key 'smtp.timeout' must be positive")


@dataclass(frozen=True)
class AlertRule:
    """Who is told of which change (one ``[[rule]]`` of the alert rules file).

    A change of a configuration's level is sent on ``channel`` if its new level is one of
    ``levels`` and its robot matches one of ``robots``.

    Attributes
    ----------
    channel : str
        ``webhook``, ``mqtt`` (the deployment's ``--webhook`` / ``--mqtt``) or ``email``.
    levels : tuple of str
        New levels that are sent (default all: O, S, H, E; O is "back to no defect", after a
        repair or a new baseline).
    robots : tuple of str
        Robot id patterns (``fnmatch``: ``cell-3-*``); default every robot.
    to : tuple of str
        E-mail only: the recipients.
    name : str
        For messages and the alert list (default ``rule N``).
    """

    channel: str
    levels: tuple[str, ...] = _LEVELS
    robots: tuple[str, ...] = ("*",)
    to: tuple[str, ...] = ()
    name: str = ""

    def __post_init__(self) -> None:
        if self.channel not in ALERT_CHANNELS:
            raise ConfigError(f"alert rule channel must be one of {', '.join(ALERT_CHANNELS)}, "
                              f"got {self.channel!r}")
        bad = [lv for lv in self.levels if lv not in _LEVELS]
        if bad or not self.levels:
            raise ConfigError(f"alert rule levels must be some of {', '.join(_LEVELS)}, got "
                              f"{list(self.levels)}")
        if not self.robots:
            raise ConfigError("alert rule robots must name at least one pattern (\"*\": all)")
        if self.channel == "email":
            if not self.to:
                raise ConfigError("an e-mail alert rule needs its recipients: to = [\"…\"]")
            bad = [a for a in self.to if "@" not in a or any(c in a for c in " ,;<>\r\n")]
            if bad:
                raise ConfigError(f"alert rule 'to' must be e-mail addresses, got {bad}")
        elif self.to:
            raise ConfigError(f"'to' is for e-mail rules; a {self.channel} rule sends to the "
                              f"deployment's --{self.channel}")

    def matches(self, robot_id: str, level: str) -> bool:
        """Whether a change of ``robot_id`` to ``level`` is sent by this rule."""
        return level in self.levels and any(fnmatch.fnmatchcase(robot_id, p)
                                            for p in self.robots)


@dataclass(frozen=True)
class AlertRules:
    """The alert rules file (``--alerts FILE``, TOML): ``[smtp]`` and ``[[rule]]`` tables.

    Without a file every configured channel (webhook, MQTT) gets every change.
    """

    rule: tuple[AlertRule, ...] = ()
    smtp: SmtpSettings | None = None

    @classmethod
    def from_toml(cls, path: str | Path) -> AlertRules:
        """Read and check an alert rules file; ConfigError naming the key if it is wrong.
        The SMTP password comes from ``JOINTSCOPE_SMTP_PASSWORD``."""
        from jointscope.config import build, read_toml

        data = read_toml(path, "alert rules")
        if isinstance(data.get("smtp"), dict) and "password" in data["smtp"]:
            raise ConfigError(f"{path}: no password in the alert rules file (it is read by "
                              "colleagues and kept in version control): set "
                              "JOINTSCOPE_SMTP_PASSWORD in the service's environment")
        rules = build(cls, data, "alert rules")
        if rules.smtp is not None and os.environ.get("JOINTSCOPE_SMTP_PASSWORD"):
            # A secret: never a field the file sets, never in repr or logs.
            object.__setattr__(rules.smtp, "password", os.environ["JOINTSCOPE_SMTP_PASSWORD"])
        return rules

    def __post_init__(self) -> None:
        named = []
        for i, r in enumerate(self.rule, 1):
            named.append(r if r.name else AlertRule(r.channel, r.levels, r.robots, r.to,
                                                    f"rule {i}"))
        object.__setattr__(self, "rule", tuple(named))
        if any(r.channel == "email" for r in self.rule) and self.smtp is None:
            raise ConfigError("e-mail alert rules need the mail server: add an [smtp] table "
                              "with host and sender")


@dataclass(frozen=True)
class ServerConfig:
    """Settings of one deployment.

    Attributes
    ----------
    db_url : str or None
        The maintenance database (``JOINTSCOPE_DB`` or ``sqlite:///jointscope.db`` if None).
    broker_url : str or None
        Celery broker (``redis://…`` or ``amqp://…``); None runs an in-process worker.
    upload_dir : Path
        Where uploads are kept under their SHA-256; shared by the server and every worker.
    max_upload_bytes : int
        Largest accepted recording; larger requests get 413.
    plan_file : Path or None
        Test plan TOML the workers analyse with (default: the thesis's procedure).
    queue : str
        The broker queue of this deployment's jobs (deployments sharing a broker need
        their own).
    visibility_timeout : float
        Redis broker only: seconds after which a job a worker took but did not finish (the
        worker died) is handed to another worker. Longer than the longest job.
    local_workers : int
        Threads of the in-process worker.
    webhook_url : str or None
        Alerts: POST each change of a condition level here (JSON, HMAC-SHA256 signed).
    webhook_secret : str or None
        The HMAC key (from ``JOINTSCOPE_WEBHOOK_SECRET``).
    mqtt_url : str or None
        Alerts: ``mqtt://host:port`` to publish levels to (QoS 1, retained).
    alert_rules : AlertRules or None
        Who is told of which change, and the mail server (``--alerts FILE``); None: every
        configured channel gets every change.
    """

    db_url: str | None = None
    broker_url: str | None = None
    upload_dir: Path = Path("uploads")
    max_upload_bytes: int = DEFAULT_MAX_UPLOAD
    plan_file: Path | None = None
    queue: str = "jointscope"
    visibility_timeout: float = 3600.0
    local_workers: int = 1
    webhook_url: str | None = None
    webhook_secret: str | None = field(default=None, repr=False)
    mqtt_url: str | None = None
    alert_rules: AlertRules | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "upload_dir", Path(self.upload_dir))
        if isinstance(self.alert_rules, str | Path):
            object.__setattr__(self, "alert_rules", AlertRules.from_toml(self.alert_rules))
        if not (isinstance(self.max_upload_bytes, int) and self.max_upload_bytes > 0):
            raise ConfigError(f"the upload size limit must be a positive number of bytes, "
                              f"got {self.max_upload_bytes!r}")
        if self.broker_url is not None and not self.broker_url.startswith(
                ("redis://", "rediss://", "amqp://", "amqps://", "pyamqp://")):
            raise ConfigError(f"--broker must be a redis:// or amqp:// URL, got "
                              f"{masked_url(self.broker_url)!r}")
        if self.webhook_url is not None and not self.webhook_secret:
            raise ConfigError("a webhook needs its signing key: set JOINTSCOPE_WEBHOOK_SECRET")
        if not self.queue or not all(c.isalnum() or c in "-_." for c in self.queue):
            raise ConfigError(f"--queue must be a name of letters, digits, '-', '_' or '.', "
                              f"got {self.queue!r}")
        if self.mqtt_url is not None and not self.mqtt_url.startswith(("mqtt://", "mqtts://")):
            raise ConfigError(f"--mqtt must be an mqtt:// or mqtts:// URL, got "
                              f"{masked_url(self.mqtt_url)!r}")
        if self.local_workers < 1:
            raise ConfigError("--workers must be at least 1")
        for rule in self.alert_rules.rule if self.alert_rules else ():
            if rule.channel in ("webhook", "mqtt") and not getattr(self, f"{rule.channel}_url"):
                raise ConfigError(f"alert {rule.name} sends to the {rule.channel}, but none is "
                                  f"configured: give --{rule.channel} URL")

    def channels(self) -> tuple[str, ...]:
        """The alert channels this deployment sends on."""
        if self.alert_rules is not None and self.alert_rules.rule:
            return tuple(c for c in ALERT_CHANNELS
                         if any(r.channel == c for r in self.alert_rules.rule))
        return tuple(name for name, url in (("webhook", self.webhook_url),
                                            ("mqtt", self.mqtt_url)) if url)

    def recipients(self, channel: str, robot_id: str, level: str) -> tuple[str, ...] | None:
        """Who on ``channel`` is told of a change of ``robot_id`` to ``level``: None if
        nobody; for e-mail the addresses (each once), otherwise ``()``."""
        if self.alert_rules is None or not self.alert_rules.rule:
            return () if channel in self.channels() else None
        matching = [r for r in self.alert_rules.rule
                    if r.channel == channel and r.matches(robot_id, level)]
        if not matching:
            return None
        return tuple(dict.fromkeys(a for r in matching for a in r.to))

    @classmethod
    def from_env(cls, **given: object) -> ServerConfig:
        """Settings from the arguments given (None: not given), else the environment
        (``JOINTSCOPE_BROKER``, ``JOINTSCOPE_UPLOAD_DIR``, ``JOINTSCOPE_MAX_UPLOAD``,
        ``JOINTSCOPE_PLAN``, ``JOINTSCOPE_QUEUE``, ``JOINTSCOPE_WEBHOOK_URL``,
        ``JOINTSCOPE_WEBHOOK_SECRET``, ``JOINTSCOPE_MQTT``, ``JOINTSCOPE_ALERTS``), else the
        defaults."""
        env = {"broker_url": "JOINTSCOPE_BROKER", "upload_dir": "JOINTSCOPE_UPLOAD_DIR",
               "max_upload_bytes": "JOINTSCOPE_MAX_UPLOAD", "plan_file": "JOINTSCOPE_PLAN",
               "queue": "JOINTSCOPE_QUEUE",
               "webhook_url": "JOINTSCOPE_WEBHOOK_URL",
               "webhook_secret": "JOINTSCOPE_WEBHOOK_SECRET", "mqtt_url": "JOINTSCOPE_MQTT",
               "alert_rules": "JOINTSCOPE_ALERTS"}
        values = {k: v for k, v in given.items() if v is not None}
        for key, var in env.items():
            if key not in values and os.environ.get(var):
                values[key] = os.environ[var]
        if isinstance(values.get("max_upload_bytes"), str):
            try:
                values["max_upload_bytes"] = int(values["max_upload_bytes"])
            except ValueError:
                raise ConfigError(f"JOINTSCOPE_MAX_UPLOAD must be a number of bytes, got "
                                  f"{values['max_upload_bytes']!r}") from None
        if "plan_file" in values:
            values["plan_file"] = Path(values["plan_file"])
        return cls(**values)

    def plan(self):
        """The :class:`~jointscope.plan.TestPlan` workers analyse with (None: the default)."""
        from jointscope.plan import TestPlan

        return TestPlan.from_toml(self.plan_file) if self.plan_file else None


def safe_url_in(message: str, url: str) -> str:
    """A message that may quote ``url`` (the store's errors name the database): its
    password masked."""
    return message.replace(url, masked_url(url))


__all__ = ["ALERT_CHANNELS", "API_PREFIX", "DEFAULT_MAX_UPLOAD", "AlertRule", "AlertRules",
           "ServerConfig", "SmtpSettings", "safe_url_in"]
