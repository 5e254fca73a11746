"""The dashboard: user accounts, sign-in, CSRF, lock-out (in-process), and the pages in a real
browser (Playwright driving Debian's Chromium against uvicorn on 127.0.0.1; skipped, saying
why, without /usr/bin/chromium). Screenshots of each page at 1280 and 800 px go to
/tmp/dash-shots/."""

import re
from datetime import UTC, datetime, timedelta
from pathlib import Path

import pytest
from sqlalchemy import select
from sqlalchemy.orm import Session

from jointscope.monitor import service
from jointscope.robot import RobotSpec

from .conftest import bearer, served, upload, wait_job

CHROMIUM = Path("/usr/bin/chromium")
SHOTS = Path("/tmp/dash-shots")
ENGINEER_PW = "engineer password 1"
VIEWER_PW = "viewer password 12"
CHROME_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
               "--disable-component-update", "--disable-sync", "--no-first-run"]
_CSRF = re.compile(r'name="csrf" value="([^"]+)"')


def csrf_of(html):
    m = _CSRF.search(html)
    assert m, "no CSRF field on the page"
    return m.group(1)


# -- in-process: accounts, sessions, CSRF, lock-out --------------------------------------------


@pytest.fixture
def people(db):
    from jointscope.server import users

    users.add_user(db, "eng", ENGINEER_PW, "engineer")
    users.add_user(db, "view", VIEWER_PW, "viewer")
    return db


def sign_in(client, name, password):
    page = client.get("/login")
    return client.post("/login", data={"name": name, "password": password,
                                       "csrf": csrf_of(page.text)}, follow_redirects=False)


def test_users_are_hashed_listed_and_removed(people):
    from jointscope.errors import ConfigError, StoreError
    from jointscope.server import users
    from jointscope.server.schema import UserRow

    assert [(u.name, u.role) for u in users.list_users(people)] == [("eng", "engineer"),
                                                                    ("view", "viewer")]
    with Session(people.engine) as s:
        stored = s.scalars(select(UserRow.hash)).all()
    assert all(h.startswith("$argon2id$") and ENGINEER_PW not in h for h in stored)
    with pytest.raises(StoreError, match="exists already"):
        users.add_user(people, "eng", ENGINEER_PW, "viewer")
    with pytest.raises(ConfigError, match="role"):
        users.add_user(people, "bot", ENGINEER_PW, "robot")
    with pytest.raises(ConfigError, match="at least 10"):
        users.add_user(people, "short", "abc", "viewer")
    new = users.sign_in(people, "view", VIEWER_PW)
    assert users.session_user(people, new.cookie).user.name == "view"
    users.remove_user(people, "view")
    assert users.session_user(people, new.cookie) is None  # the session ended with the user
    with pytest.raises(StoreError, match="no user"):
        users.remove_user(people, "view")


def test_lockout_after_five_failures_for_fifteen_minutes(people):
    from jointscope.server import users

    t0 = datetime(2026, 3, 1, 12, 0, tzinfo=UTC)
    for i in range(5):
        with pytest.raises(users.SignInError, match="locked" if i == 4 else "wrong user name"):
            users.sign_in(people, "eng", "not the password", now=t0 + timedelta(seconds=i))
    with pytest.raises(users.SignInError, match="locked"):  # the right password, too late
        users.sign_in(people, "eng", ENGINEER_PW, now=t0 + timedelta(minutes=14))
    ok = users.sign_in(people, "eng", ENGINEER_PW, now=t0 + timedelta(minutes=16))
    assert ok.user.role == "engineer"
    # Unknown names are counted too (a lock-out tells nothing about which names exist).
    for _ in range(5):
        with pytest.raises(users.SignInError):
            users.sign_in(people, "nobody", "x" * 12, now=t0)
    with pytest.raises(users.SignInError, match="locked"):
        users.sign_in(people, "nobody", "x" * 12, now=t0)


def test_session_cookie_flags_and_tokens_keep_working(people, config, tokens):
    from fastapi.testclient import TestClient

    from jointscope.server.app import create_app

    app = create_app(config, store=people)
    with TestClient(app) as c:
        r = sign_in(c, "eng", ENGINEER_PW)
        assert r.status_code == 303 and r.headers["location"] == "/fleet"
        cookie = r.headers["set-cookie"]
        assert "jst_session=" in cookie and "HttpOnly" in cookie
        assert "samesite=lax" in cookie.lower() and "Secure" not in cookie
        page = c.get("/fleet")
        assert page.status_code == 200 and "twin-1" in page.text
        assert "default-src 'none'" in page.headers["content-security-policy"]
        # The API takes tokens only: the session cookie is not a credential there.
        assert c.get("/api/v1/status").status_code == 401
        assert c.get("/api/v1/status", headers=bearer(tokens["viewer"])).status_code == 200
    with TestClient(app, base_url="https://testserver") as c:
        assert "Secure" in sign_in(c, "eng", ENGINEER_PW).headers["set-cookie"]
    with TestClient(app) as c:
        r = sign_in(c, "eng", "wrong password!")
        assert r.status_code == 401 and "wrong user name or password" in r.text
        assert c.get("/fleet", follow_redirects=False).headers["location"] \
            .startswith("/login?next=")


@pytest.mark.parametrize("target, expected", [
    ("/robots/twin-1?x=1", "/robots/twin-1?x=1"), ("//evil.example/", "/fleet"),
    ("/\\evil.example", "/fleet"), ("/\t/evil.example", "/fleet"),
    ("https://evil.example/", "/fleet"), ("", "/fleet")])
def test_sign_in_goes_back_to_this_site_only(target, expected):
    from jointscope.server.dashboard import _safe_next

    assert _safe_next(target) == expected


def test_forms_without_csrf_are_refused(people, config):
    from fastapi.testclient import TestClient

    from jointscope.server.app import create_app

    with TestClient(create_app(config, store=people)) as c:
        c.get("/login")
        r = c.post("/login", data={"name": "eng", "password": ENGINEER_PW})
        assert r.status_code == 403 and "jst_session" not in r.headers.get("set-cookie", "")
        assert sign_in(c, "eng", ENGINEER_PW).status_code == 303
        r = c.post("/robots/twin-1/baseline", data={"test": ["1", "2"]})
        assert r.status_code == 403 and "CSRF" in r.text
        r = c.post("/robots/twin-1/baseline", data={"test": ["1", "2"], "csrf": "forged"})
        assert r.status_code == 403
        assert c.post("/logout", data={}).status_code == 403
        assert c.get("/fleet").status_code == 200  # still signed in


def test_cli_user_add_list_remove(db, monkeypatch):
    from typer.testing import CliRunner

    from jointscope.cli import app

    monkeypatch.setenv("JOINTSCOPE_DB", db.url)
    run = CliRunner().invoke
    r = run(app, ["user", "add", "carol", "--role", "viewer", "--password-stdin"],
            input="a long enough password\n")
    assert r.exit_code == 0, r.output
    r = run(app, ["user", "list", "--json"])
    assert '"carol"' in r.output and '"viewer"' in r.output
    r = run(app, ["user", "add", "dave", "--role", "robot", "--password-stdin"],
            input="a long enough password\n")
    assert r.exit_code == 2
    assert run(app, ["user", "remove", "carol"]).exit_code == 0
    assert run(app, ["user", "remove", "carol"]).exit_code == 2


# -- in a browser ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def live(tmp_path_factory, robot_spec, recordings):
    """uvicorn on 127.0.0.1 with an in-process worker and SQLite: twin-1 with three healthy
    tests as its baseline and a test with shoulder friction; twin-2 with no test yet."""
    pytest.importorskip("uvicorn", reason="the fleet service needs the 'server' extra")
    import httpx

    from jointscope.server import auth, users
    from jointscope.server.app import create_app
    from jointscope.server.config import ServerConfig

    tmp = tmp_path_factory.mktemp("dash")
    store = service.open_store(f"sqlite:///{tmp / 'fleet.db'}")
    store.upgrade()
    service.add_robot(store, robot_spec)
    service.add_robot(store, RobotSpec.from_dict({**robot_spec.to_dict(), "id": "twin-2"}))
    users.add_user(store, "eng", ENGINEER_PW, "engineer")
    users.add_user(store, "view", VIEWER_PW, "viewer")
    token = auth.create_token(store, "engineer", name="uploads").token
    config = ServerConfig(db_url=store.url, upload_dir=tmp / "uploads",
                          max_upload_bytes=4_000_000)
    with served(create_app(config, store=store)) as url:
        with httpx.Client(base_url=url, timeout=60) as api:
            ids = []
            for path in recordings:
                job = upload(api, token, path, robot_id="twin-1").json()
                done = wait_job(lambda j: api.get(f"/api/v1/jobs/{j}", headers=bearer(token))
                                .json(), job["job"])
                assert done["status"] == "done", done
                ids.append(done["outcome"]["test"])
            r = api.post("/api/v1/robots/twin-1/baseline", headers=bearer(token),
                         json={"tests": ids[:3]})
            assert r.status_code == 201, r.text
        yield {"url": url, "tests": ids}
    store.close()


def test_behind_a_tls_proxy_the_cookies_are_secure(live):
    """uvicorn takes X-Forwarded-Proto from a proxy on 127.0.0.1 as the request's scheme."""
    import httpx

    with httpx.Client(base_url=live["url"]) as c:
        page = c.get("/login", headers={"X-Forwarded-Proto": "https"})
        assert "Secure" in page.headers["set-cookie"]
        token = csrf_of(page.text)  # (a client sends a Secure cookie over https only)
        r = c.post("/login", headers={"X-Forwarded-Proto": "https",
                                      "Cookie": f"jst_login_csrf={token}"},
                   data={"name": "view", "password": VIEWER_PW, "csrf": token})
        assert r.status_code == 303
        assert "Secure" in r.headers["set-cookie"] and "HttpOnly" in r.headers["set-cookie"]
        page = c.get("/login")
        assert "Secure" not in page.headers["set-cookie"]


@pytest.fixture(scope="module")
def browser():
    if not CHROMIUM.exists():
        pytest.skip(f"no Chromium at {CHROMIUM} (apt-get install chromium)")
    sync_api = pytest.importorskip("playwright.sync_api", reason="Playwright is not installed")
    with sync_api.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROME_ARGS)
        yield b
        b.close()


def shoot(page, name):
    SHOTS.mkdir(exist_ok=True)
    for width in (1280, 800):
        page.set_viewport_size({"width": width, "height": 900})
        page.screenshot(path=str(SHOTS / f"{name}-{width}.png"), full_page=True)
    page.set_viewport_size({"width": 1280, "height": 900})


def browser_sign_in(page, url, name, password):
    page.goto(f"{url}/fleet")
    assert "/login" in page.url  # sent to sign in first
    page.get_by_label("User name").fill(name)
    page.get_by_label("Password").fill(password)
    page.get_by_role("button", name="Sign in").click()
    page.wait_for_url(f"{url}/fleet")


def test_engineer_signs_in_sees_filters_opens_and_signs_out(live, browser):
    url = live["url"]
    page = browser.new_page()
    requested = []
    page.on("request", lambda req: requested.append(req.url))
    page.goto(f"{url}/login")
    shoot(page, "login")
    browser_sign_in(page, url, "eng", ENGINEER_PW)
    table = page.locator("table.fleet tbody")
    assert table.locator("tr").count() == 2
    assert "twin-1" in table.inner_text() and "twin-2" in table.inner_text()
    assert "no assessment yet" in page.locator(".counts").inner_text()
    shoot(page, "fleet")

    page.get_by_label("Show level").select_option("none")
    page.get_by_role("button", name="Filter").click()
    page.wait_for_url("**/fleet?level=none*")
    rows = page.locator("table.fleet tbody tr")
    assert rows.count() == 1 and "twin-2" in rows.inner_text()

    page.goto(f"{url}/fleet")
    page.get_by_role("link", name="twin-1", exact=True).click()
    page.wait_for_url(f"{url}/robots/twin-1")
    assert "What to do:" in page.locator(".verdict").inner_text()
    assert page.locator("input[type=checkbox][name=test]").count() == len(live["tests"])
    shoot(page, "robot")
    page.locator(f"a[href='/tests/{live['tests'][-1]}/report']").first.click()
    page.wait_for_url(f"{url}/tests/{live['tests'][-1]}/report")
    assert page.locator("img[src^='data:image/png']").count() >= 1
    shoot(page, "report")
    page.goto(f"{url}/robots/twin-1")

    # Set a baseline with the checkboxes (the same three healthy tests again).
    for box in page.locator("input[type=checkbox][name=test]").all():
        box.uncheck()
    for t in live["tests"][:3]:
        page.locator(f"#t{t}").check()
    page.get_by_role("button", name="Set baseline from the checked tests").click()
    assert "set from tests" in page.locator(".notice.ok").inner_text()

    page.goto(f"{url}/alerts")
    assert page.get_by_role("heading", name="Alerts", exact=True).is_visible()
    shoot(page, "alerts")

    page.get_by_role("button", name="Sign out").click()
    page.wait_for_url(f"{url}/login")
    page.goto(f"{url}/fleet")
    assert "/login" in page.url
    page.close()
    # Nothing was fetched from anywhere but the app (no CDN, no external asset).
    assert requested and all(u.startswith(url + "/") or u.startswith("data:")
                             for u in requested), [u for u in requested if url not in u]


def test_viewer_sees_no_baseline_form_and_cannot_post_it(live, browser):
    url = live["url"]
    context = browser.new_context()
    page = context.new_page()
    browser_sign_in(page, url, "view", VIEWER_PW)
    page.goto(f"{url}/robots/twin-1")
    assert page.locator("input[type=checkbox]").count() == 0
    assert page.get_by_role("button", name="Set baseline from the checked tests").count() == 0
    shoot(page, "robot-viewer")
    token = page.locator("form.signout input[name=csrf]").get_attribute("value")
    r = context.request.post(f"{url}/robots/twin-1/baseline",
                             form={"csrf": token, "test": str(live["tests"][0])})
    assert r.status == 403 and "may not set baselines" in r.text()
    context.close()


def test_browser_post_without_csrf_is_refused(live, browser):
    url = live["url"]
    context = browser.new_context()
    page = context.new_page()
    r = context.request.post(f"{url}/login", form={"name": "eng", "password": ENGINEER_PW})
    assert r.status == 403
    browser_sign_in(page, url, "eng", ENGINEER_PW)
    r = context.request.post(f"{url}/robots/twin-1/baseline",
                             form={"test": str(live["tests"][0])})
    assert r.status == 403 and "CSRF" in r.text()
    page.goto(f"{url}/fleet")
    assert page.url == f"{url}/fleet"  # still signed in
    context.close()
