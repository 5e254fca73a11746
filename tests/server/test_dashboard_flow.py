"""The maintenance flow in a real browser (Playwright driving Debian's Chromium) on the
demo's fleet, uploaded through the API of uvicorn on 127.0.0.1: sign in, the fleet, filter
to H/E, a robot, acknowledge its alert, record a repair, set a baseline, the test page,
alerts, audit log, sign out; live updates without a reload; a viewer sees no maintenance
form and is refused (403) when posting one anyway; posts without the CSRF token are
refused. Screenshots of every page at 1280 and 800 px in /tmp/dash-shots/."""


import pytest

from jointscope.monitor import service

from .conftest import served
from .test_dashboard import (
    CHROME_ARGS,
    CHROMIUM,
    ENGINEER_PW,
    VIEWER_PW,
    browser_sign_in,
    shoot,
)


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    """The demo's fleet (four twins, two weeks of growing faults) uploaded through the API
    of a live server; an engineer and a viewer."""
    pytest.importorskip("uvicorn", reason="the fleet service needs the 'server' extra")
    import httpx

    from jointscope.server import auth, users
    from jointscope.server.app import create_app
    from jointscope.server.config import ServerConfig
    from jointscope.workflows.serve import FLEET, upload_fleet

    tmp = tmp_path_factory.mktemp("flow")
    store = service.open_store(f"sqlite:///{tmp / 'fleet.db'}")
    store.upgrade()
    users.add_user(store, "eng", ENGINEER_PW, "engineer")
    users.add_user(store, "view", VIEWER_PW, "viewer")
    token = auth.create_token(store, "admin", name="uploads").token
    config = ServerConfig(db_url=store.url, upload_dir=tmp / "uploads")
    with served(create_app(config, store=store)) as url:
        with httpx.Client(base_url=url, timeout=120) as api:
            upload_fleet(api, token, tmp / "recs", weeks=2)
        yield {"url": url, "store": store, "token": token,
               "robots": [r.id for r in FLEET]}
    store.close()


@pytest.fixture(scope="module")
def browser():
    if not CHROMIUM.exists():
        pytest.skip(f"no Chromium at {CHROMIUM} (apt-get install chromium)")
    sync_api = pytest.importorskip("playwright.sync_api", reason="Playwright is not installed")
    with sync_api.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROME_ARGS)
        yield b
        b.close()


def _acting(store):
    """The robots with an open H or E alert, worst first."""
    return [a for a in service.alerts(store, include_closed=False) if a.level in "HE"]


def test_engineer_acknowledges_repairs_and_sets_a_baseline(fleet, browser):
    url, store = fleet["url"], fleet["store"]
    page = browser.new_page()
    requested = []
    page.on("request", lambda req: requested.append(req.url))
    errors = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    browser_sign_in(page, url, "eng", ENGINEER_PW)
    rows = page.locator("table.fleet tbody tr")
    assert rows.count() == len(fleet["robots"])
    assert page.locator("svg.spark").count() >= 3
    shoot(page, "flow-fleet")

    page.get_by_label("Show level").select_option("HE")
    page.get_by_role("button", name="Filter").click()
    page.wait_for_url("**/fleet?level=HE*")
    acting = _acting(store)
    assert acting, "the demo's faults should reach H or E within two weeks"
    shown = page.locator("table.fleet tbody tr")
    assert shown.count() == len({a.robot for a in acting})
    shoot(page, "flow-fleet-HE")
    page.get_by_label("Cell / line").select_option("line 2 / cell B")
    page.get_by_label("overdue only").check()
    page.get_by_label("Sort").select_option("last_test")
    page.get_by_label("Show level").select_option("")
    page.get_by_role("button", name="Filter").click()
    page.wait_for_url("**/fleet?*overdue=1*")
    assert "twin-4" in page.locator("table.fleet tbody").inner_text()  # missed its visits
    shoot(page, "flow-fleet-cell-overdue")

    target = acting[0]
    page.goto(f"{url}/fleet?level=HE")
    page.get_by_role("link", name=target.robot, exact=True).click()
    page.wait_for_url(f"{url}/robots/{target.robot}")
    assert page.locator("img[src^='data:image/png']").count() >= 2  # trend and chain
    assert "Open alert" in page.locator("main").inner_text()
    shoot(page, "flow-robot")

    section = page.locator(f"section[aria-labelledby='cfg-{target.config}']")
    section.get_by_label("Note").fill("heard it too; parts ordered")
    section.get_by_role("button", name="Acknowledge").click()
    assert "acknowledged by eng" in page.locator(".notice.ok").inner_text()
    section = page.locator(f"section[aria-labelledby='cfg-{target.config}']")
    assert "heard it too; parts ordered" in section.inner_text()

    if section.locator("details.repair").get_attribute("open") is None:
        section.get_by_text("Record a repair of this configuration's drive").click()
    section.get_by_label("What was repaired (required)").fill("elbow gearhead replaced")
    section.get_by_role("button", name="Record repair").click()
    assert "repair recorded" in page.locator(".notice.ok").inner_text()
    section = page.locator(f"section[aria-labelledby='cfg-{target.config}']")
    assert "new healthy reference" in section.inner_text()
    shoot(page, "flow-robot-repaired")

    # Set the baseline again from the healthy tests (as after a repair, from new ones).
    baseline = service.list_baselines(store, target.robot)
    chosen = next(b for b in baseline if b.config_key == target.config).test_ids
    for box in section.locator("input[type=checkbox][name=test]").all():
        box.uncheck()
    for t in chosen:
        section.locator(f"#t{t}").check()
    section.get_by_label("Why these tests").fill("the healthy tests, again")
    section.get_by_role("button", name="Set baseline from the checked tests").click()
    assert "set from tests" in page.locator(".notice.ok").inner_text()
    assert "the healthy tests, again" in page.locator("#audit").inner_text()

    test_id = target.latest_test
    page.goto(f"{url}/tests/{test_id}")
    assert page.get_by_role("link", name="The FRFs as UFF 58").is_visible()
    page.frame_locator("iframe.report").locator("img").first.wait_for()
    shoot(page, "flow-test")
    with page.expect_download() as dl:
        page.get_by_role("link", name="The FRFs as UFF 58").click()
    assert dl.value.suggested_filename == f"test-{test_id}-frf.uff"

    page.goto(f"{url}/alerts")
    assert "repaired, by eng" in page.locator("main").inner_text()
    shoot(page, "flow-alerts")
    page.goto(f"{url}/audit")
    log = page.locator("table.audit tbody").inner_text()
    for text in ("elbow gearhead replaced", "heard it too", "the healthy tests, again",
                 "demo: the 3 healthy"):
        assert text in log, text
    shoot(page, "flow-audit")
    page.goto(f"{url}/tests/999999")
    shoot(page, "flow-error")

    page.goto(f"{url}/fleet")
    page.get_by_role("button", name="Sign out").click()
    page.wait_for_url(f"{url}/login")
    page.close()
    assert not errors, errors
    assert requested and all(u.startswith(url + "/") or u.startswith("data:")
                             for u in requested), [u for u in requested if url not in u]


def test_the_fleet_page_updates_without_a_reload(fleet, browser):
    import httpx

    url, store = fleet["url"], fleet["store"]
    page = browser.new_page()
    browser_sign_in(page, url, "eng", ENGINEER_PW)
    page.evaluate("window.notReloaded = true")
    open_ = _acting(store) or service.alerts(store, include_closed=False)
    target = open_[0]
    before = page.locator("table.fleet").inner_text()
    with httpx.Client(base_url=url) as api:  # another client records a repair
        r = api.post(f"/api/v1/robots/{target.robot}/repairs",
                     headers={"Authorization": f"Bearer {fleet['token']}"},
                     json={"config": target.config, "note": "from the API"})
        assert r.status_code == 201, r.text
    page.locator("#live", has_text="Updated").wait_for(timeout=20000)
    assert page.evaluate("window.notReloaded === true")  # swapped in place
    assert page.locator("table.fleet").inner_text() != before
    page.close()


def test_viewer_sees_no_maintenance_form_and_cannot_post_one(fleet, browser):
    url, store = fleet["url"], fleet["store"]
    context = browser.new_context()
    page = context.new_page()
    browser_sign_in(page, url, "view", VIEWER_PW)
    robot = fleet["robots"][0]
    page.goto(f"{url}/robots/{robot}")
    for name in ("Acknowledge", "Record repair", "Set baseline from the checked tests"):
        assert page.get_by_role("button", name=name).count() == 0
    assert page.locator("input[type=checkbox], textarea").count() == 0
    assert page.get_by_role("link", name="Audit log").count() == 0
    shoot(page, "flow-robot-viewer")
    page.goto(f"{url}/alerts")
    assert page.get_by_role("button", name="Acknowledge").count() == 0
    token = page.locator("form.signout input[name=csrf]").get_attribute("value")
    config = service.status(store, robot)[0].config
    test = service.tests(store, robot)[-1].id
    before = len(service.maintenance_events(store))
    for path, form, refusal in (
            ("acknowledge", {"test": str(test), "note": "x"}, "may not acknowledge"),
            ("repair", {"config": config, "note": "x"}, "may not record repairs"),
            ("baseline", {"test": str(test)}, "may not set baselines")):
        r = context.request.post(f"{url}/robots/{robot}/{path}", form={"csrf": token, **form})
        assert r.status == 403 and refusal in r.text(), path
    assert context.request.get(f"{url}/audit").status == 403
    assert len(service.maintenance_events(store)) == before
    context.close()


def test_maintenance_posts_without_csrf_are_refused(fleet, browser):
    url, store = fleet["url"], fleet["store"]
    context = browser.new_context()
    page = context.new_page()
    browser_sign_in(page, url, "eng", ENGINEER_PW)
    robot = fleet["robots"][0]
    config = service.status(store, robot)[0].config
    before = len(service.maintenance_events(store))
    for path, form in (("acknowledge", {"test": "1"}),
                       ("repair", {"config": config, "note": "x"})):
        r = context.request.post(f"{url}/robots/{robot}/{path}", form=form)
        assert r.status == 403 and "CSRF" in r.text(), path
    assert len(service.maintenance_events(store)) == before
    page.goto(f"{url}/fleet")
    assert page.url == f"{url}/fleet"  # still signed in
    context.close()


def test_keyboard_only_acknowledgement_on_the_alerts_page(fleet, browser):
    url, store = fleet["url"], fleet["store"]
    page = browser.new_page()
    browser_sign_in(page, url, "eng", ENGINEER_PW)
    page.goto(f"{url}/alerts")
    page.keyboard.press("Tab")
    assert page.evaluate("document.activeElement.textContent") == "Skip to content"
    unacknowledged = [a for a in service.alerts(store, include_closed=False)
                      if a.acknowledged is None]
    if not unacknowledged:
        pytest.skip("every alert of the demo fleet is acknowledged already")
    a = unacknowledged[0]
    field = page.get_by_label(f"Note for {a.robot}, {a.excited_joint} excitation")
    for _ in range(60):  # Tab through the page to the alert's note field
        page.keyboard.press("Tab")
        if field.evaluate("el => el === document.activeElement"):
            break
    else:
        pytest.fail("the note field cannot be reached with Tab")
    page.keyboard.type("seen on the night shift")
    page.keyboard.press("Enter")
    page.wait_for_url("**/alerts?done=*")
    assert "acknowledged by eng" in page.locator(".notice.ok").inner_text()
    assert "seen on the night shift" in page.locator("table.open-alerts").inner_text()
    page.close()
