"""The dashboard's maintenance flow in-process (TestClient): fleet filters, sort and
sparklines, the robot page's figures and forms, acknowledging, repairing, the audit log,
the test page and its downloads, /live.json; the same through the API; the role and CSRF
checks on every post."""

import re

import pytest

from jointscope.monitor import service
from jointscope.robot import RobotSpec

from .conftest import bearer, upload, wait_job

ENGINEER_PW = "engineer password 1"
VIEWER_PW = "viewer password 12"
_CSRF = re.compile(r'name="csrf" value="([^"]+)"')


def csrf_of(html):
    m = _CSRF.search(html)
    assert m, "no CSRF field on the page"
    return m.group(1)


@pytest.fixture
def site(db, config, tokens, recordings, robot_spec):
    """twin-1 (cell A, three healthy tests as the baseline, one with shoulder friction),
    uploaded through the API; twin-2 (cell B) with no test; an engineer and a viewer."""
    from fastapi.testclient import TestClient

    from jointscope.server import users
    from jointscope.server.app import create_app

    service.add_robot(db, RobotSpec.from_dict({**robot_spec.to_dict(), "id": "twin-2",
                                               "cell": "B", "schedule_days": 7}))
    users.add_user(db, "eng", ENGINEER_PW, "engineer")
    users.add_user(db, "view", VIEWER_PW, "viewer")
    with TestClient(create_app(config, store=db)) as c:
        ids = []
        for path in recordings:
            job = upload(c, tokens["engineer"], path, robot_id="twin-1").json()
            done = wait_job(lambda j: c.get(f"/api/v1/jobs/{j}",
                                            headers=bearer(tokens["engineer"])).json(),
                            job["job"])
            assert done["status"] == "done", done
            ids.append(done["outcome"]["test"])
        r = c.post("/api/v1/robots/twin-1/baseline", headers=bearer(tokens["engineer"]),
                   json={"tests": ids[:3], "note": "commissioning"})
        assert r.status_code == 201, r.text
        service.assess_stored(db, ids[3])
        yield c, ids


def sign_in(c, name, password):
    page = c.get("/login")
    r = c.post("/login", data={"name": name, "password": password,
                               "csrf": csrf_of(page.text)}, follow_redirects=False)
    assert r.status_code == 303
    return csrf_of(c.get("/fleet").text)


def test_fleet_filters_sorts_and_sparklines(site):
    c, ids = site
    sign_in(c, "view", VIEWER_PW)
    level = service.assessment(c.app.state.ctx.store, ids[3]).level
    assert level in "SHE"
    page = c.get("/fleet").text
    assert page.count('<svg class="spark"') == 1  # twin-2 has no score yet
    assert "overdue" in page and '<script src="/dashboard.js"' in page
    assert "script-src 'self'" in c.get("/fleet").headers["content-security-policy"]
    he = c.get("/fleet?level=HE").text
    assert ("twin-1" in he) == (level in "HE") and "/robots/twin-2" not in he
    b = c.get("/fleet?cell=B").text
    assert "/robots/twin-2" in b and "/robots/twin-1" not in b
    overdue = c.get("/fleet?overdue=1").text  # the tests are of February: both overdue
    assert "/robots/twin-1" in overdue and "/robots/twin-2" in overdue
    by_robot = c.get("/fleet?sort=robot").text
    assert by_robot.index("/robots/twin-1") < by_robot.index("/robots/twin-2")
    assert c.get("/fleet?sort=nonsense").status_code == 400
    assert c.get("/fleet?level=X").status_code == 400
    js = c.get("/dashboard.js")
    assert js.status_code == 200 and "live.json" in js.text
    assert len(c.get("/live.json").json()["stamp"]) == 16


def test_acknowledge_repair_baseline_and_audit(site, tokens):
    c, ids = site
    csrf = sign_in(c, "eng", ENGINEER_PW)
    page = c.get("/robots/twin-1").text
    assert "Open alert" in page and "Not acknowledged" in page
    assert page.count('src="data:image/png;base64,') >= 2  # trend and chain figures
    assert "commissioning" in page  # the baseline's reason, from the API's note

    r = c.post("/robots/twin-1/acknowledge", data={"csrf": csrf, "test": str(ids[3]),
                                                   "note": "bearing noise heard"})
    assert r.status_code == 200 and "acknowledged by eng" in r.text
    alerts_page = c.get("/alerts").text
    assert "bearing noise heard" in alerts_page and "Open alerts" in alerts_page

    key = service.test_summary(c.app.state.ctx.store, ids[3]).config_key
    r = c.post("/robots/twin-1/repair", data={"csrf": csrf, "config": key, "note": ""})
    assert r.status_code == 400 and "write a note" in r.text
    r = c.post("/robots/twin-1/repair", data={"csrf": csrf, "config": key,
                                              "note": "shoulder bearing replaced"})
    assert r.status_code == 200 and "repair recorded" in r.text
    assert "The tests after the repair are the new healthy reference" in r.text
    assert "Open alert" not in r.text
    assert "repaired, by eng" in c.get("/alerts").text
    assert "Repaired" in c.get("/fleet").text

    r = c.post("/robots/twin-1/baseline", data={"csrf": csrf, "test": [str(i) for i in ids[:3]],
                                                "note": "healthy again"})
    assert r.status_code == 200 and "set from tests" in r.text
    audit = c.get("/audit").text
    for text in ("healthy again", "shoulder bearing replaced", "bearing noise heard",
                 "commissioning", "token ", "eng"):
        assert text in audit, text
    # The API: the same log, open alerts, and a repair recorded with a token.
    r = c.get("/api/v1/robots/twin-1/events", headers=bearer(tokens["engineer"]))
    assert [e["kind"] for e in r.json()["events"]] == ["baseline", "repaired",
                                                      "acknowledged", "baseline"]
    r = c.get("/api/v1/condition-alerts?closed=true", headers=bearer(tokens["viewer"]))
    assert r.status_code == 200 and r.json()["alerts"][0]["status"] == "repaired"
    r = c.post("/api/v1/robots/twin-1/repairs", headers=bearer(tokens["engineer"]),
               json={"config": key[:8], "note": "gear re-greased"})
    assert r.status_code == 201 and r.json()["by"].startswith("token ")
    r = c.post("/api/v1/robots/twin-1/acknowledgements", headers=bearer(tokens["engineer"]),
               json={"test": ids[0]})
    assert r.status_code == 422 and "no open alert" in r.json()["error"]


@pytest.mark.parametrize("role, status", [("robot", 403), ("viewer", 403), ("engineer", 201),
                                          ("admin", 201)])
def test_api_repair_needs_an_engineer(site, tokens, role, status):
    c, ids = site
    key = service.test_summary(c.app.state.ctx.store, ids[3]).config_key
    r = c.post("/api/v1/robots/twin-1/repairs", headers=bearer(tokens[role]),
               json={"config": key, "note": "x"})
    assert r.status_code == status, r.text
    r = c.get("/api/v1/robots/twin-1/events", headers=bearer(tokens[role]))
    assert r.status_code == (403 if status == 403 else 200)
    assert c.post("/api/v1/robots/twin-1/repairs", json={"config": key, "note": "x"}) \
        .status_code == 401


def test_a_viewer_cannot_see_or_post_the_maintenance_forms(site):
    c, ids = site
    csrf = sign_in(c, "view", VIEWER_PW)
    page = c.get("/robots/twin-1").text
    assert "/acknowledge" not in page and "/repair" not in page and "/baseline" not in page
    assert "Audit log" not in page and "/acknowledge" not in c.get("/alerts").text
    key = service.test_summary(c.app.state.ctx.store, ids[3]).config_key
    r = c.post("/robots/twin-1/acknowledge", data={"csrf": csrf, "test": str(ids[3])})
    assert r.status_code == 403 and "may not acknowledge" in r.text
    r = c.post("/robots/twin-1/repair", data={"csrf": csrf, "config": key, "note": "x"})
    assert r.status_code == 403 and "may not record repairs" in r.text
    assert c.get("/audit").status_code == 403
    assert service.maintenance_events(c.app.state.ctx.store, "twin-1")[0].kind == "baseline"


def test_posts_without_csrf_are_refused(site):
    c, ids = site
    sign_in(c, "eng", ENGINEER_PW)
    key = service.test_summary(c.app.state.ctx.store, ids[3]).config_key
    for path, data in (("/robots/twin-1/acknowledge", {"test": str(ids[3])}),
                       ("/robots/twin-1/repair", {"config": key, "note": "x"})):
        r = c.post(path, data=data)
        assert r.status_code == 403 and "CSRF" in r.text
        assert c.post(path, data={**data, "csrf": "forged"}).status_code == 403
    assert len(service.maintenance_events(c.app.state.ctx.store, "twin-1")) == 1


def test_test_page_downloads_the_upload_and_the_frfs(site, recordings, tmp_path):
    from jointscope import io

    c, ids = site
    sign_in(c, "view", VIEWER_PW)
    page = c.get(f"/tests/{ids[3]}")
    assert page.status_code == 200 and "Warnings about the recording" in page.text
    assert f'src="/tests/{ids[3]}/report"' in page.text
    assert "frame-ancestors 'self'" in c.get(f"/tests/{ids[3]}/report") \
        .headers["content-security-policy"]
    raw = c.get(f"/tests/{ids[3]}/recording")
    assert raw.status_code == 200 and raw.content == recordings[3].read_bytes()
    assert 'filename="friction.h5"' in raw.headers["content-disposition"]
    uff = c.get(f"/tests/{ids[3]}/frf.uff")
    assert uff.status_code == 200
    path = tmp_path / "frf.uff"
    path.write_bytes(uff.content)
    frf = io.read(path)
    assert frf.values.shape[0] == 4 and frf.coherence is not None
    expected = service.spectra(c.app.state.ctx.store, ids[3], "A").frf
    assert abs(frf.values[0] - expected).max() < 1e-6 * abs(expected).max()
    assert c.get("/tests/99999").status_code == 404
    assert c.get("/robots/twin-1/report").status_code == 200


def test_every_form_control_has_a_label(site):
    """Accessible basics: each visible input, select and textarea of every page is named by
    a <label for> or an aria-label; every image has an alt text."""
    from html.parser import HTMLParser

    class Controls(HTMLParser):
        def __init__(self):
            super().__init__()
            self.fors, self.controls, self.images = set(), [], []

        def handle_starttag(self, tag, attrs):
            a = dict(attrs)
            if tag == "label" and a.get("for"):
                self.fors.add(a["for"])
            elif tag in ("input", "select", "textarea") and a.get("type") != "hidden":
                self.controls.append(a)
            elif tag == "img":
                self.images.append(a)

    c, ids = site
    sign_in(c, "eng", ENGINEER_PW)
    for path in ("/fleet", "/robots/twin-1", "/alerts", "/audit", f"/tests/{ids[3]}",
                 "/fleet?level=HE&sort=alarm"):
        page = Controls()
        page.feed(c.get(path).text)
        unnamed = [x for x in page.controls
                   if not x.get("aria-label") and x.get("id") not in page.fors]
        assert not unnamed, (path, unnamed)
        assert all(img.get("alt") for img in page.images), path


def test_a_test_id_beyond_the_database_s_range_is_a_404_page(tmp_path):
    """Not the driver's OverflowError as a 500: the pages about a test check the id."""
    from fastapi.testclient import TestClient

    from jointscope.monitor import service
    from jointscope.server import users
    from jointscope.server.app import create_app
    from jointscope.server.config import ServerConfig

    store = service.open_store(f"sqlite:///{tmp_path / 'd.db'}")
    store.upgrade()
    users.add_user(store, "ann", "correct horse battery", "viewer")
    with TestClient(create_app(ServerConfig(db_url=store.url, upload_dir=tmp_path),
                               store=store)) as c:
        page = c.get("/login")
        token = page.text.split('name="csrf" value="')[1].split('"')[0]
        c.post("/login", data={"name": "ann", "password": "correct horse battery",
                               "csrf": token})
        for suffix in ("", "/recording", "/frf.uff", "/report"):
            r = c.get(f"/tests/{2**64}{suffix}")
            assert r.status_code == 404 and "no test" in r.text, suffix
