"""Alerts on a change of level: recorded when a job stores the test, delivered apart from
ingestion with retries — a signed webhook, and a retained QoS 1 MQTT message."""

import json
import threading
import time
from datetime import UTC, datetime, timedelta
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from jointscope.monitor import service

from .conftest import bearer, port_open, upload, wait_job

pytest.importorskip("fastapi", reason="the fleet service needs the 'server' extra")
API = "/api/v1"
SECRET = "not-a-real-secret"


@pytest.fixture
def receiver():
    """A webhook receiver on 127.0.0.1 that answers 500 to the first request, then 200."""
    got = []

    class Handler(BaseHTTPRequestHandler):
        def do_POST(self):
            body = self.rfile.read(int(self.headers["Content-Length"]))
            got.append((dict(self.headers), body))
            self.send_response(500 if len(got) == 1 else 200)
            self.end_headers()

        def log_message(self, *args):
            pass

    server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}/hook", got
    server.shutdown()
    thread.join(5)


@pytest.fixture
def baselined(db, recordings):
    """Twin-1 with a baseline of its first two healthy tests (the third assessed)."""
    ids = [service.ingest_file(db, p, robot_id="twin-1", new_config=True).test
           for p in recordings[:3]]
    service.set_baseline(db, "twin-1", ids[:2])
    return service.assessment(db, ids[2]).level


def test_a_level_change_alerts_by_webhook_with_retries_and_does_not_hold_up_the_job(
        db, baselined, receiver, tmp_path, tokens, recordings):
    from fastapi.testclient import TestClient

    from jointscope.server import alerts
    from jointscope.server.app import create_app
    from jointscope.server.config import ServerConfig

    url, got = receiver
    config = ServerConfig(db_url=db.url, upload_dir=tmp_path / "up", webhook_url=url,
                          webhook_secret=SECRET)
    with TestClient(create_app(config, store=db)) as client:
        get = lambda j: client.get(f"{API}/jobs/{j}", headers=bearer(tokens["viewer"])).json()  # noqa: E731
        job = wait_job(get, upload(client, tokens["robot"], recordings[3]).json()["job"])
        assert job["status"] == "done"
        level = job["outcome"]["level"]
        assert level != baselined
        deadline = time.monotonic() + 40  # first try fails (500); the retry 5 s later works
        while True:
            (alert,) = client.get(f"{API}/alerts", headers=bearer(tokens["viewer"])).json()[
                "alerts"]
            if alert["status"] == "sent" or time.monotonic() > deadline:
                break
            time.sleep(0.5)
    assert alert["status"] == "sent" and alert["attempts"] == 2, alert
    assert alert["old_level"] == baselined and alert["level"] == level
    assert alert["last_error"] == "OSError: the webhook answered HTTP 500"
    assert len(got) == 2 and got[0][1] == got[1][1]  # the same alert, sent again
    headers, body = got[1]
    assert headers["X-Jointscope-Alert"] == str(alert["id"])
    assert alerts.verify_signature(SECRET, headers[alerts.SIGNATURE_HEADER], body)
    assert not alerts.verify_signature("other", headers[alerts.SIGNATURE_HEADER], body)
    assert not alerts.verify_signature(SECRET, headers[alerts.SIGNATURE_HEADER], body + b" ")
    sent = json.loads(body)
    assert sent["robot"] == "twin-1" and sent["excited_joint"] == "shoulder"
    assert sent["level"] == level and sent["old_level"] == baselined
    assert sent["test"] == job["outcome"]["test"] and sent["alert"] == alert["id"]


def test_no_alert_without_a_change_and_retries_back_off(db, baselined, recordings, tmp_path):
    from jointscope.server import alerts
    from jointscope.server.config import ServerConfig

    config = ServerConfig(db_url=db.url, upload_dir=tmp_path, webhook_url="http://127.0.0.1:9/x",
                          webhook_secret=SECRET)
    out = service.ingest_file(db, recordings[3], robot_id="twin-1")
    (alert_id,) = alerts.on_ingest(db, config, out)
    assert alerts.on_ingest(db, config, out) == []  # the newest level is this one already
    now = datetime.now(UTC)
    assert alerts.deliver_due(db, config, now) == 0  # nobody listens on port 9
    (a,) = alerts.list_alerts(db)
    assert a["status"] == "pending" and a["attempts"] == 1 and a["last_error"]
    assert alerts.deliver_due(db, config, now + timedelta(seconds=4)) == 0
    assert alerts.list_alerts(db)[0]["attempts"] == 1  # not due before 5 s
    alerts.deliver_due(db, config, now + timedelta(seconds=6))
    assert alerts.list_alerts(db)[0]["attempts"] == 2  # then 10 s more, and so on
    assert a["id"] == alert_id


def test_a_level_change_is_published_retained_over_mqtt(db, baselined, recordings, tmp_path):
    if not port_open(1883):
        pytest.skip("no MQTT broker answering at 127.0.0.1:1883")
    import paho.mqtt.client as mqtt

    from jointscope.server import alerts
    from jointscope.server.config import ServerConfig

    config = ServerConfig(db_url=db.url, upload_dir=tmp_path, mqtt_url="mqtt://127.0.0.1:1883")
    out = service.ingest_file(db, recordings[3], robot_id="twin-1")
    alerts.on_ingest(db, config, out)
    assert alerts.deliver_due(db, config) == 1
    topic = alerts.topic("twin-1", "shoulder")
    got = []
    sub = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2)
    sub.on_message = lambda c, u, msg: got.append(msg)
    sub.connect("127.0.0.1", 1883)
    sub.subscribe(topic, qos=1)  # after the publication: only a retained message comes
    sub.loop_start()
    try:
        deadline = time.monotonic() + 10
        while not got and time.monotonic() < deadline:
            time.sleep(0.05)
        assert got, "no retained message"
        assert got[0].retain and got[0].qos == 1
        payload = json.loads(got[0].payload)
        assert payload["level"] == out.assessment.level and payload["test"] == out.test
    finally:
        sub.publish(topic, b"", qos=1, retain=True).wait_for_publish(5)  # clear it
        sub.loop_stop()
        sub.disconnect()
    assert alerts.list_alerts(db)[0]["status"] == "sent"


def test_an_e_mail_says_how_the_kind_was_read():
    """A model-free kind is marked as such; one by the library (or an alert recorded before
    kind_by existed) is not."""
    from jointscope.server.alerts import email_message
    from jointscope.server.config import SmtpSettings

    smtp = SmtpSettings(host="127.0.0.1", sender="jointscope@example.org")
    alert = {"alert": 3, "robot": "r1", "excited_joint": "J2", "config": "k", "test": 9,
             "recorded_at": "2026-12-25T08:00:00+00:00", "old_level": "O", "level": "S",
             "meaning": "repair at the earliest convenience", "located_joint": "J2",
             "fault_kind": "friction", "kind_by": "harmonics", "score": 4.2,
             "to": ["m@example.org"]}
    assert "Located at joint J2 (friction, by its harmonics)." in \
        email_message(smtp, alert).get_content()
    del alert["kind_by"]
    assert "Located at joint J2 (friction)." in email_message(smtp, alert).get_content()
