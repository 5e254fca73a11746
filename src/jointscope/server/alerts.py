"""Alerts on a change of a test configuration's condition level: webhook, MQTT, e-mail.

When a job's test becomes the newest assessed test of its configuration and its level
differs from the one before (or is the first), one alert row per configured channel is
written (``pending``). Delivery is separate from ingestion: a dispatcher thread of the API
server (:class:`Dispatcher`) sends what is due, and a channel that fails is tried again
later with a growing delay, so a receiver that is down never holds up or fails a job.

- Webhook: ``POST`` of the alert as JSON, signed: header ``X-Jointscope-Signature:
  t=<unix time>,sha256=<hex>``, the HMAC-SHA256 with the shared key of ``<t>.<body>``
  (the receiver recomputes it and checks ``t`` is recent, which also stops replays);
  ``X-Jointscope-Alert`` carries the alert's id (delivery is at-least-once: deduplicate by
  it). Any 2xx is success.
- MQTT (paho-mqtt): the alert as JSON to ``jointscope/<robot>/<excited_joint>/level``, QoS 1,
  retained, so a subscriber that connects later gets the current level. An alert overtaken
  by a newer one of the same topic is not sent (``superseded``): the retained message must
  be the newest level.
- E-mail (SMTP, :class:`~jointscope.server.config.SmtpSettings`): a plain-text message to the
  recipients of every matching rule, subject ``[jointscope] <robot>: <old> → <new> (<meaning>)``;
  header ``X-Jointscope-Alert`` carries the alert's id.

Which change goes where is the deployment's alert rules (:class:`AlertRules`, ``--alerts``):
by new level and robot id pattern; without rules every configured channel gets every change.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import logging
import threading
import time
from collections.abc import Mapping
from datetime import UTC, datetime, timedelta
from typing import Any
from urllib.parse import urlsplit

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from jointscope.monitor import service
from jointscope.monitor.service import IngestOutcome
from jointscope.monitor.store import Store
from jointscope.server.config import ServerConfig, SmtpSettings
from jointscope.server.schema import AlertRow

log = logging.getLogger("jointscope.server")

SIGNATURE_HEADER = "X-Jointscope-Signature"
#: Tries before an alert is given up (``failed``); the delay doubles from 5 s up to 1 h.
MAX_ATTEMPTS = 12
FIRST_DELAY, MAX_DELAY = 5.0, 3600.0
#: While one process sends an alert, others leave it alone this long (then it is due
#: again: the sender died).
LEASE = timedelta(seconds=60)
SEND_TIMEOUT = 10.0


def _aware(t: datetime) -> datetime:
    return t if t.tzinfo is not None else t.replace(tzinfo=UTC)


def channels(config: ServerConfig) -> list[str]:
    """The alert channels a deployment sends on."""
    return list(config.channels())


def on_ingest(store: Store, config: ServerConfig, outcome: IngestOutcome) -> list[int]:
    """Record the alerts a job's outcome calls for; the ids of those recorded now.

    Idempotent (a test's alerts are recorded once, however often its job runs), so a job
    run again after its worker died records what the first run could not. Never raises:
    an alert that cannot be recorded is logged; the job's test is stored whatever happens
    here."""
    if not channels(config) or outcome.assessment is None:
        return []
    try:
        return _record(store, config, outcome)
    except Exception:
        log.exception("test %s: could not record its alerts", outcome.test)
        return []


def _record(store: Store, config: ServerConfig, outcome: IngestOutcome) -> list[int]:
    a = outcome.assessment
    key = service.test_summary(store, outcome.test).config_key
    history = service.assessments(store, outcome.robot, key)
    if not history or history[-1].test != outcome.test:
        return []  # an older test filled in: the configuration's state did not change
    old = history[-2].level if len(history) > 1 else None
    if old == a.level:
        return []
    payload = {"robot": outcome.robot, "excited_joint": a.excited_joint, "config": key,
               "test": a.test, "recorded_at": a.recorded_at, "old_level": old,
               "level": a.level, "meaning": a.meaning, "located_joint": a.located_joint,
               "fault_kind": a.fault_kind, "kind_by": a.kind_method,
               "score": a.to_dict()["score"]}
    now = datetime.now(UTC)
    ids = []
    with Session(store.engine) as s, s.begin():
        done = set(s.scalars(select(AlertRow.channel).where(AlertRow.test_id == a.test)))
        for channel in channels(config):
            to = config.recipients(channel, outcome.robot, a.level)
            if channel in done or to is None:
                continue  # recorded by an earlier run of the job, or no rule asks for it
            row = AlertRow(robot_id=outcome.robot, excited_joint=a.excited_joint,
                           config_key=key, test_id=a.test, old_level=old, new_level=a.level,
                           channel=channel, payload="", status="pending", attempts=0,
                           created_at=now, next_attempt_at=now)
            s.add(row)
            s.flush()
            extra = {"to": list(to)} if channel == "email" else {}
            row.payload = json.dumps({"alert": row.id, **payload, **extra})
            ids.append(row.id)
    log.info("test %s: level %s -> %s, alerts %s", a.test, old, a.level, ids)
    return ids


# -- delivery ----------------------------------------------------------------------------------


def sign(secret: str, timestamp: int, body: bytes) -> str:
    """The signature header's value for a webhook body."""
    mac = hmac.new(secret.encode(), f"{timestamp}.".encode() + body, hashlib.sha256)
    return f"t={timestamp},sha256={mac.hexdigest()}"


def verify_signature(secret: str, header: str, body: bytes, tolerance: float = 300.0,
                     now: float | None = None) -> bool:
    """Check a webhook's signature (what a receiver does; in constant time)."""
    try:
        parts = dict(p.split("=", 1) for p in header.split(","))
        t = int(parts["t"])
    except (ValueError, KeyError):
        return False
    if abs((time.time() if now is None else now) - t) > tolerance:
        return False
    return hmac.compare_digest(sign(secret, t, body), header)


def _send_webhook(config: ServerConfig, alert_id: int, body: bytes) -> None:
    import httpx

    headers = {"Content-Type": "application/json", "X-Jointscope-Alert": str(alert_id),
               SIGNATURE_HEADER: sign(config.webhook_secret or "", int(time.time()), body)}
    r = httpx.post(config.webhook_url, content=body, headers=headers, timeout=SEND_TIMEOUT)
    if not 200 <= r.status_code < 300:
        raise OSError(f"the webhook answered HTTP {r.status_code}")


def topic(robot: str, excited_joint: str) -> str:
    """The MQTT topic of a configuration's level (MQTT's wildcards and separators in a name
    become '_')."""
    def clean(x: str) -> str:
        return "".join("_" if c in "/+#" else c for c in x)

    return f"jointscope/{clean(robot)}/{clean(excited_joint)}/level"


def _send_mqtt(config: ServerConfig, topic_name: str, body: bytes) -> None:
    import paho.mqtt.client as mqtt

    url = urlsplit(config.mqtt_url or "")
    client = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2,
                         client_id=f"jointscope-{threading.get_ident()}-{time.monotonic_ns()}")
    if url.username:
        client.username_pw_set(url.username, url.password)
    if url.scheme == "mqtts":
        client.tls_set()
    client.connect(url.hostname or "127.0.0.1", url.port or 1883, keepalive=30)
    client.loop_start()
    try:
        info = client.publish(topic_name, body, qos=1, retain=True)
        info.wait_for_publish(timeout=SEND_TIMEOUT)
        if not info.is_published():
            raise OSError("the MQTT broker did not acknowledge the message")
    finally:
        client.disconnect()
        client.loop_stop()


def email_message(smtp: SmtpSettings, alert: Mapping[str, Any]):
    """The e-mail of an alert (payload as recorded): an :class:`email.message.EmailMessage`."""
    from email.message import EmailMessage
    from email.utils import formatdate, make_msgid

    old = alert["old_level"] or "first assessment"
    where = f"{alert['robot']}, {alert['excited_joint']} excited"
    lines = [f"Robot {alert['robot']}: the condition of its {alert['excited_joint']}-excited "
             f"test changed from {old} to {alert['level']} — {alert['meaning']}.", ""]
    if alert.get("located_joint"):
        by = ", by its harmonics" if alert.get("kind_by") == "harmonics" else ""
        kind = f" ({alert['fault_kind']}{by})" if alert.get("fault_kind") else ""
        lines.append(f"Located at joint {alert['located_joint']}{kind}.")
    lines += [f"Test {alert['test']}, recorded {alert['recorded_at']}; change score "
              f"{alert['score']:.2f}." if isinstance(alert.get("score"), int | float) else
              f"Test {alert['test']}, recorded {alert['recorded_at']}.", "",
              "The robot's page of the jointscope dashboard has the history and what to do.",
              f"(alert {alert['alert']}; configuration {alert['config']})"]
    msg = EmailMessage()
    msg["Subject"] = f"[jointscope] {where}: {old} → {alert['level']} ({alert['meaning']})"
    msg["From"] = smtp.sender
    msg["To"] = ", ".join(alert["to"])
    msg["Date"] = formatdate(localtime=False)
    msg["Message-ID"] = make_msgid(domain=smtp.sender.rsplit("@", 1)[1])
    msg["X-Jointscope-Alert"] = str(alert["alert"])
    msg.set_content("\n".join(lines))
    return msg


def _send_email(config: ServerConfig, body: bytes) -> None:
    import smtplib
    import ssl

    smtp = config.alert_rules.smtp if config.alert_rules else None
    if smtp is None:
        raise OSError("no mail server is configured ([smtp] of the alert rules)")
    alert = json.loads(body)
    msg = email_message(smtp, alert)
    context = ssl.create_default_context()
    cls = smtplib.SMTP_SSL if smtp.ssl else smtplib.SMTP
    kwargs = {"context": context} if smtp.ssl else {}
    with cls(smtp.host, smtp.port, timeout=smtp.timeout, **kwargs) as client:
        if smtp.starttls:
            client.starttls(context=context)
        if smtp.username:
            client.login(smtp.username, smtp.password or "")
        refused = client.send_message(msg)
    if refused:  # some recipients refused, the others have it: say who, do not resend
        log.warning("alert %s: the mail server refused %s", alert["alert"],
                    ", ".join(sorted(refused)))


def deliver_due(store: Store, config: ServerConfig, now: datetime | None = None) -> int:
    """Send every alert that is due, oldest first; returns how many were sent. A failure
    is recorded with the time of the next try."""
    now = now or datetime.now(UTC)
    with Session(store.engine) as s:
        due = list(s.scalars(select(AlertRow).where(AlertRow.status == "pending",
                                                    AlertRow.next_attempt_at <= now)
                             .order_by(AlertRow.id)))
        s.expunge_all()
    sent = 0
    for alert in due:
        if _claim(store, alert, now):
            sent += _deliver(store, config, alert, now)
    return sent


def _claim(store: Store, alert: AlertRow, now: datetime) -> bool:
    """Lease the alert to this process (another process's dispatcher may see it too)."""
    with Session(store.engine) as s, s.begin():
        r = s.execute(update(AlertRow).where(
            AlertRow.id == alert.id, AlertRow.status == "pending",
            AlertRow.next_attempt_at == alert.next_attempt_at).values(
            next_attempt_at=now + LEASE))
        return r.rowcount == 1


def _deliver(store: Store, config: ServerConfig, alert: AlertRow, now: datetime) -> bool:
    body = alert.payload.encode()
    try:
        if alert.channel == "mqtt":
            with Session(store.engine) as s:
                newer = s.scalar(select(AlertRow.id).where(
                    AlertRow.channel == "mqtt", AlertRow.robot_id == alert.robot_id,
                    AlertRow.excited_joint == alert.excited_joint, AlertRow.id > alert.id))
            if newer is not None:
                _finish(store, alert.id, status="superseded")
                return False
            _send_mqtt(config, topic(alert.robot_id, alert.excited_joint), body)
        elif alert.channel == "webhook":
            _send_webhook(config, alert.id, body)
        elif alert.channel == "email":
            _send_email(config, body)
        else:
            raise OSError(f"no channel {alert.channel!r} is configured")
    except Exception as exc:  # network, broker, receiver: try again later
        attempts = alert.attempts + 1
        delay = min(MAX_DELAY, FIRST_DELAY * 2 ** (attempts - 1))
        message = f"{exc.__class__.__name__}: {exc}"[:500]
        log.warning("alert %s (%s): attempt %d failed: %s", alert.id, alert.channel, attempts,
                    message)
        _finish(store, alert.id, status="failed" if attempts >= MAX_ATTEMPTS else "pending",
                attempts=attempts, last_error=message,
                next_attempt_at=now + timedelta(seconds=delay))
        return False
    _finish(store, alert.id, status="sent", attempts=alert.attempts + 1,
            sent_at=datetime.now(UTC))
    log.info("alert %s (%s) sent", alert.id, alert.channel)
    return True


def _finish(store: Store, alert_id: int, **values: Any) -> None:
    with Session(store.engine) as s, s.begin():
        s.execute(update(AlertRow).where(AlertRow.id == alert_id).values(**values))


def list_alerts(store: Store, robot_id: str | None = None,
                limit: int = 100) -> list[dict[str, Any]]:
    """The newest alerts (optionally of one robot) with their delivery state."""
    with Session(store.engine) as s:
        q = select(AlertRow).order_by(AlertRow.id.desc()).limit(limit)
        if robot_id is not None:
            q = q.where(AlertRow.robot_id == robot_id)
        return [_alert_dict(r) for r in s.scalars(q)]


def _alert_dict(r: AlertRow) -> Mapping[str, Any]:
    return {"id": r.id, "channel": r.channel, "status": r.status, "attempts": r.attempts,
            "robot": r.robot_id, "excited_joint": r.excited_joint, "test": r.test_id,
            "old_level": r.old_level, "level": r.new_level,
            "created_at": _aware(r.created_at).isoformat(),
            "sent_at": None if r.sent_at is None else _aware(r.sent_at).isoformat(),
            "last_error": r.last_error}


class Dispatcher:
    """A thread of the API server that sends due alerts every ``interval`` seconds."""

    def __init__(self, store: Store, config: ServerConfig, interval: float = 2.0) -> None:
        self.store, self.config, self.interval = store, config, interval
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        if not channels(self.config):
            return
        self._thread = threading.Thread(target=self._run, name="jointscope-alerts",
                                        daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2 * SEND_TIMEOUT)

    def _run(self) -> None:
        while not self._stop.wait(self.interval):
            try:
                deliver_due(self.store, self.config)
            except Exception:  # the database went away: try again next round
                log.exception("alerts: delivery round failed")


__all__ = ["SIGNATURE_HEADER", "Dispatcher", "channels", "deliver_due", "email_message",
           "list_alerts", "on_ingest", "sign", "topic", "verify_signature"]
