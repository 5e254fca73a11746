"""Alert rules (who is told of which level, by which channel) and e-mail alerts through a
real SMTP server (aiosmtpd, on 127.0.0.1 in the test)."""

import logging
import socket
from datetime import UTC, datetime, timedelta
from email import message_from_bytes
from email.header import decode_header, make_header

import pytest

from jointscope.errors import ConfigError
from jointscope.monitor import service

pytest.importorskip("fastapi", reason="the fleet service needs the 'server' extra")
aiosmtpd = pytest.importorskip("aiosmtpd", reason="the e-mail tests need aiosmtpd (test extra)")

PASSWORD = "smtp-secret-do-not-print"


@pytest.fixture
def smtp_server():
    """An SMTP server on 127.0.0.1 that keeps what it receives; AUTH PLAIN/LOGIN for the
    user 'alerts' with PASSWORD (over plain TCP: the test talks to loopback only)."""
    from aiosmtpd.controller import Controller
    from aiosmtpd.smtp import AuthResult

    received = []

    class Handler:
        async def handle_DATA(self, server, session, envelope):
            received.append(envelope)
            return "250 OK"

    def authenticator(server, session, envelope, mechanism, auth_data):
        ok = (auth_data.login, auth_data.password) == (b"alerts", PASSWORD.encode())
        return AuthResult(success=ok)

    with socket.socket() as probe:  # a free port (aiosmtpd's start() cannot take port 0)
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    controller = Controller(Handler(), hostname="127.0.0.1", port=port,
                            authenticator=authenticator, auth_require_tls=False)
    controller.start()
    try:
        yield port, received
    finally:
        controller.stop()


@pytest.fixture
def baselined(db, recordings):
    ids = [service.ingest_file(db, p, robot_id="twin-1", new_config=True).test
           for p in recordings[:3]]
    service.set_baseline(db, "twin-1", ids[:2])
    return service.assessment(db, ids[2]).level


def _rules(tmp_path, text, monkeypatch=None, password=None):
    from jointscope.server.config import AlertRules

    if monkeypatch is not None:
        if password is None:
            monkeypatch.delenv("JOINTSCOPE_SMTP_PASSWORD", raising=False)
        else:
            monkeypatch.setenv("JOINTSCOPE_SMTP_PASSWORD", password)
    path = tmp_path / "alerts.toml"
    path.write_text(text)
    return AlertRules.from_toml(path)


def test_rules_choose_channel_recipients_by_level_and_robot(tmp_path, monkeypatch):
    from jointscope.server.config import ServerConfig

    rules = _rules(tmp_path, """
[smtp]
host = "127.0.0.1"
sender = "jointscope@plant.example"

[[rule]]
channel = "email"
to = ["planner@plant.example", "night-shift@plant.example"]
levels = ["H", "E"]

[[rule]]
name = "cell 3 team"
channel = "email"
to = ["cell3@plant.example", "planner@plant.example"]
robots = ["cell3-*"]

[[rule]]
channel = "webhook"
levels = ["S", "H", "E", "O"]
""", monkeypatch)
    config = ServerConfig(upload_dir=tmp_path, alert_rules=rules,
                          webhook_url="http://127.0.0.1:9/hook", webhook_secret="k")
    assert config.channels() == ("webhook", "email")
    assert [r.name for r in rules.rule] == ["rule 1", "cell 3 team", "rule 3"]
    assert config.recipients("email", "cell1-r4", "S") is None
    assert config.recipients("email", "cell1-r4", "H") == ("planner@plant.example",
                                                          "night-shift@plant.example")
    # Each address once, however many rules name it.
    assert config.recipients("email", "cell3-r1", "E") == (
        "planner@plant.example", "night-shift@plant.example", "cell3@plant.example")
    assert config.recipients("email", "cell3-r1", "O") == ("cell3@plant.example",
                                                          "planner@plant.example")
    assert config.recipients("webhook", "any", "O") == ()
    assert config.recipients("mqtt", "any", "E") is None  # no rule for MQTT
    # No rules: every configured channel, every change (as before rules existed).
    plain = ServerConfig(upload_dir=tmp_path, mqtt_url="mqtt://127.0.0.1:1883")
    assert plain.channels() == ("mqtt",) and plain.recipients("mqtt", "x", "O") == ()


@pytest.mark.parametrize("text, message", [
    ('[[rule]]\nchannel = "email"\nto = ["a@b.c"]\n', "need the mail server"),
    ('[smtp]\nhost = "h"\nsender = "s@x.y"\n[[rule]]\nchannel = "email"\n',
     "needs its recipients"),
    ('[smtp]\nhost = "h"\nsender = "s@x.y"\npassword = "p"\n', "JOINTSCOPE_SMTP_PASSWORD"),
    ('[[rule]]\nchannel = "sms"\n', "channel must be one of webhook, mqtt, email"),
    ('[[rule]]\nchannel = "webhook"\nlevels = ["X"]\n', "levels must be some of O, S, H, E"),
    ('[[rule]]\nchannel = "webhook"\nto = ["a@b.c"]\n', "'to' is for e-mail rules"),
    ('[smtp]\nhost = "h"\nsender = "nobody"\n', "smtp.sender"),
    ('[smtp]\nhost = "h"\nsender = "s@x.y"\nport = 70000\n', "smtp.port"),
    ('[[rules]]\nchannel = "webhook"\n', "unknown alert rules key 'rules'"),
    ('[[rule]]\nchannel = "email"\nto = ["a@b.c, d@e.f"]\n', "must be e-mail addresses"),
    ('rule = 3\n', "must be a list"),
    ('not toml', "not valid TOML"),
])
def test_bad_rules_are_one_clear_error(tmp_path, text, message):
    with pytest.raises(ConfigError, match=message):
        _rules(tmp_path, text)


def test_a_rule_for_an_unconfigured_channel_is_refused(tmp_path):
    from jointscope.server.config import ServerConfig

    rules = _rules(tmp_path, '[[rule]]\nchannel = "mqtt"\n')
    with pytest.raises(ConfigError, match="give --mqtt URL"):
        ServerConfig(upload_dir=tmp_path, alert_rules=rules)


def test_a_level_change_is_mailed_to_the_rules_recipients(
        db, baselined, recordings, tmp_path, smtp_server, monkeypatch, caplog):
    from jointscope.server import alerts
    from jointscope.server.config import ServerConfig

    port, received = smtp_server
    rules = _rules(tmp_path, f"""
[smtp]
host = "127.0.0.1"
port = {port}
sender = "jointscope@plant.example"
username = "alerts"

[[rule]]
channel = "email"
to = ["maintenance@plant.example", "planner@plant.example"]

[[rule]]
channel = "email"
to = ["elsewhere@plant.example"]
robots = ["other-*"]
""", monkeypatch, password=PASSWORD)
    assert PASSWORD not in repr(rules)
    config = ServerConfig(db_url=db.url, upload_dir=tmp_path, alert_rules=rules)
    out = service.ingest_file(db, recordings[3], robot_id="twin-1")
    assert out.assessment.level != baselined
    caplog.set_level(logging.DEBUG)
    (alert_id,) = alerts.on_ingest(db, config, out)
    assert alerts.deliver_due(db, config) == 1
    (a,) = alerts.list_alerts(db)
    assert (a["id"], a["channel"], a["status"], a["attempts"]) == (alert_id, "email", "sent", 1)
    (envelope,) = received
    assert envelope.mail_from == "jointscope@plant.example"
    assert sorted(envelope.rcpt_tos) == ["maintenance@plant.example", "planner@plant.example"]
    msg = message_from_bytes(envelope.content)
    subject = str(make_header(decode_header(msg["Subject"])))
    level = out.assessment.level
    assert subject.startswith(f"[jointscope] twin-1, shoulder excited: {baselined} → {level}")
    assert msg["X-Jointscope-Alert"] == str(alert_id)
    body = msg.get_payload(decode=True).decode()
    assert f"test {out.test}," in body.lower() and out.assessment.meaning in body
    assert PASSWORD not in caplog.text and PASSWORD not in envelope.content.decode()


def test_an_unreachable_mail_server_is_retried_and_never_blocks_ingestion(
        db, baselined, recordings, tmp_path, monkeypatch, smtp_server):
    from jointscope.server import alerts
    from jointscope.server.config import ServerConfig

    port, received = smtp_server
    text = """
[smtp]
host = "127.0.0.1"
port = {port}
sender = "jointscope@plant.example"
timeout = 2

[[rule]]
channel = "email"
to = ["maintenance@plant.example"]
"""
    down = ServerConfig(db_url=db.url, upload_dir=tmp_path,
                        alert_rules=_rules(tmp_path, text.format(port=9), monkeypatch))
    out = service.ingest_file(db, recordings[3], robot_id="twin-1")
    (alert_id,) = alerts.on_ingest(db, down, out)  # recorded whatever the mail server does
    now = datetime.now(UTC)
    assert alerts.deliver_due(db, down, now) == 0
    (a,) = alerts.list_alerts(db)
    assert a["status"] == "pending" and a["attempts"] == 1 and "Connection" in a["last_error"]
    # The mail server is back (the deployment's rules now point at it): the retry delivers.
    up = ServerConfig(db_url=db.url, upload_dir=tmp_path,
                      alert_rules=_rules(tmp_path, text.format(port=port), monkeypatch))
    assert alerts.deliver_due(db, up, now + timedelta(seconds=6)) == 1
    assert alerts.list_alerts(db)[0]["status"] == "sent" and len(received) == 1
    assert message_from_bytes(received[0].content)["X-Jointscope-Alert"] == str(alert_id)


@pytest.mark.parametrize("command", [["serve"], ["worker", "--broker", "redis://127.0.0.1:1/0"]])
def test_the_commands_refuse_bad_rules_in_one_line(tmp_path, command):
    from typer.testing import CliRunner

    from jointscope.cli import app

    bad = tmp_path / "alerts.toml"
    bad.write_text('[[rule]]\nchannel = "email"\nto = ["a@b.c"]\n')
    result = CliRunner().invoke(app, [*command, "--alerts", str(bad), "--upload-dir",
                                      str(tmp_path)])
    assert result.exit_code == 2
    assert result.output.strip().splitlines() == [
        "error: e-mail alert rules need the mail server: add an [smtp] table with host and "
        "sender"]
