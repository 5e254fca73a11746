"""The fleet service's commands: serve (the HTTP API), worker (Celery), reprocess, token
create/list/revoke, and upload (a robot cell's store-and-forward client).

They need the ``server`` extra; each imports :mod:`jointscope.server` when it runs, so the
rest of the CLI works without it.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from jointscope.cli import render
from jointscope.cli.common import (
    DbOption,
    JsonOption,
    RobotOption,
    _flag,
    _info,
    add_command,
    error_line,
    import_extra,
    new_app,
    note,
    result_line,
    ui,
)
from jointscope.errors import ConfigError, JointscopeError

BrokerOption = Annotated[str | None, typer.Option(
    "--broker", envvar="JOINTSCOPE_BROKER", metavar="URL",
    help="Celery broker, redis://host:6379/0 or amqp://user@host:5672// (default: an "
         "in-process worker).")]
UploadDirOption = Annotated[Path | None, typer.Option(
    "--upload-dir", envvar="JOINTSCOPE_UPLOAD_DIR", metavar="DIR",
    help="Where uploads are kept by content hash; shared by the server and every worker "
         "(default: ./uploads).")]
QueueOption = Annotated[str | None, typer.Option(
    "--queue", envvar="JOINTSCOPE_QUEUE", metavar="NAME",
    help="The broker queue of this deployment (default: jointscope).")]
WebhookOption = Annotated[str | None, typer.Option(
    "--webhook", envvar="JOINTSCOPE_WEBHOOK_URL", metavar="URL",
    help="Alerts: POST each change of a level here, signed with JOINTSCOPE_WEBHOOK_SECRET.")]
MqttOption = Annotated[str | None, typer.Option(
    "--mqtt", envvar="JOINTSCOPE_MQTT", metavar="URL",
    help="Alerts: publish levels to this broker, mqtt://host:1883 (QoS 1, retained).")]
AlertsOption = Annotated[Path | None, typer.Option(
    "--alerts", envvar="JOINTSCOPE_ALERTS", metavar="FILE",
    help="Alert rules TOML: who is told of which level, by which channel ([[rule]]), and "
         "the mail server for e-mail ([smtp]; its password from JOINTSCOPE_SMTP_PASSWORD). "
         "Without it every configured channel gets every change. See docs/service.md.")]
PlanOption = Annotated[Path | None, typer.Option(
    "--plan", envvar="JOINTSCOPE_PLAN", help="Test plan TOML the workers analyse with "
    "(default: the thesis's procedure).")]


def register(app: typer.Typer) -> None:
    """Add serve, worker, reprocess, upload and the token group to the root app."""
    token_app = new_app(help="API tokens of the fleet service (stored as hashes only).")
    add_command(app, serve)
    add_command(app, worker)
    add_command(app, reprocess)
    add_command(app, upload)
    add_command(token_app, token_create, "create")
    add_command(token_app, token_list, "list")
    add_command(token_app, token_revoke, "revoke")
    app.add_typer(token_app, name="token")


def _server():
    """The jointscope.server package (needs the 'server' extra)."""
    # Imported for their dependencies: a missing one fails here, with its name.
    for module in ("jointscope.server.app", "jointscope.server.tasks"):
        import_extra(module, "server", "the fleet service needs")
    import jointscope.server as server

    return server


def _log_service() -> None:
    """Log the service's work (requests, jobs) to stderr at INFO; -q: errors only."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    for name in ("jointscope.server", "celery"):
        logger = logging.getLogger(name)
        logger.handlers = [handler]
        logger.propagate = False
        logger.setLevel(logging.ERROR if ui.quiet else logging.INFO)
    # The store checks its schema revision on every operation; Alembic notes each check.
    logging.getLogger("alembic").setLevel(logging.WARNING)


def _config(**given: Any):
    from jointscope.server.config import ServerConfig

    return ServerConfig.from_env(**given)


def serve(
    db: DbOption = None,
    broker: BrokerOption = None,
    host: Annotated[str, typer.Option("--host", help="Address to listen on.")] = "127.0.0.1",
    port: Annotated[int, typer.Option("--port", min=1, max=65535)] = 8000,
    upload_dir: UploadDirOption = None,
    max_upload: Annotated[int | None, typer.Option(
        "--max-upload", metavar="BYTES", envvar="JOINTSCOPE_MAX_UPLOAD",
        help="Largest accepted upload (default 64 MiB).")] = None,
    plan: PlanOption = None,
    workers: Annotated[int, typer.Option(
        "--workers", min=1, help="Threads of the in-process worker (without --broker).")] = 1,
    queue: QueueOption = None,
    webhook: WebhookOption = None,
    mqtt: MqttOption = None,
    alerts: AlertsOption = None,
) -> None:
    """Run the fleet service's HTTP API (docs at /api/v1/docs).

    Without --broker, uploads are processed by a worker inside this process: one command
    runs the whole service. With --broker, run 'jointscope worker' on one or more machines
    sharing the database and the upload directory. An SQLite database is created or
    migrated on start; a PostgreSQL one must be migrated first ('jointscope db upgrade').
    Listens on 127.0.0.1 unless --host says otherwise: put it behind a TLS proxy before
    opening it to a network. Examples:

      jointscope serve

      jointscope serve --port 8080

      jointscope serve --db postgresql+psycopg://maint@db/maint --broker redis://mq:6379/0
    """
    _server()
    import uvicorn

    from jointscope.monitor import service
    from jointscope.server.app import create_app

    config = _config(db_url=db, broker_url=broker, upload_dir=upload_dir,
                     max_upload_bytes=max_upload, plan_file=plan, local_workers=workers,
                     queue=queue, webhook_url=webhook, mqtt_url=mqtt, alert_rules=alerts)
    _log_service()
    store = service.open_store(config.db_url)
    if store.engine.dialect.name == "sqlite":
        store.upgrade()  # the laptop case: one command, no separate migration step
    app = create_app(config, store=store)
    note(f"serving http://{host}:{port}/api/v1 (database {_safe(store.url)}, "
         f"{'broker ' + _safe(config.broker_url) if config.broker_url else 'in-process worker'}"
         f", uploads in {config.upload_dir})")
    # Uvicorn's access log prints the query string as sent; the service logs its own,
    # without secrets (jointscope.server.access).
    uvicorn.run(app, host=host, port=port, access_log=False, log_level="warning",
                server_header=False)


def _safe(url: str | None) -> str:
    from jointscope.monitor.store import masked_url

    return masked_url(url or "")


def worker(
    broker: BrokerOption = None,
    db: DbOption = None,
    upload_dir: UploadDirOption = None,
    plan: PlanOption = None,
    concurrency: Annotated[int, typer.Option(
        "--concurrency", min=1, help="Jobs processed at once (worker processes).")] = 1,
    visibility_timeout: Annotated[float, typer.Option(
        "--visibility-timeout", metavar="S", min=1,
        help="Redis broker: seconds after which a job of a lost worker goes to another "
             "(longer than the longest job).")] = 3600.0,
    queue: QueueOption = None,
    webhook: WebhookOption = None,
    mqtt: MqttOption = None,
    alerts: AlertsOption = None,
) -> None:
    """Run a Celery worker that processes uploaded tests (needs --broker).

    Start one per machine (or several); they share the database and the upload directory
    with the server, and its alert settings (--webhook, --mqtt, --alerts: a worker records
    the alerts of the tests it stores; the server sends them). A worker killed mid-job loses
    nothing: the broker hands the job to another worker, and the file's hash makes the
    second run find or store the one test.
    Examples:

      jointscope worker --broker redis://mq:6379/0 --db postgresql+psycopg://maint@db/maint

      jointscope worker --broker amqp://guest:guest@127.0.0.1:5672// --concurrency 2
    """
    if not broker:
        raise ConfigError("a worker needs the broker the server sends jobs through: give "
                          "--broker URL (or set JOINTSCOPE_BROKER)")
    _server()
    from jointscope.server.tasks import run_worker

    config = _config(db_url=db, broker_url=broker, upload_dir=upload_dir, plan_file=plan,
                     visibility_timeout=visibility_timeout, queue=queue, webhook_url=webhook,
                     mqtt_url=mqtt, alert_rules=alerts)
    _log_service()
    note(f"worker: broker {_safe(broker)}, uploads in {config.upload_dir}")
    run_worker(config, concurrency=concurrency)


def reprocess(
    robot: RobotOption = None,
    db: DbOption = None,
    broker: BrokerOption = None,
    upload_dir: UploadDirOption = None,
    plan: PlanOption = None,
    queue: QueueOption = None,
    replace: Annotated[bool, _flag("--replace", help="Analyse stored tests again under "
                                   "--plan: those analysed under another plan are deleted "
                                   "(with their baselines) and ingested anew.")] = False,
    yes: Annotated[bool, _flag("--yes", "-y", help="Do not ask before --replace deletes.")
                   ] = False,
    json_out: JsonOption = False,
) -> None:
    """Queue a robot's stored uploads again, each with the fields it was uploaded with.

    For uploads whose jobs failed (robot not yet registered, a baseline missing, a broker
    that was down) once the cause is fixed; an upload whose test is stored completes with
    that test. After a change of plan, --replace analyses the stored tests again under the
    plan the workers now use (--plan): each test analysed under another plan is deleted —
    with the baselines made from it, since they no longer compare like with like — and its
    upload is ingested anew as a new configuration; then set the baselines again from the
    re-analysed healthy tests. With --broker the jobs go to the workers; without, they run
    here and each outcome prints. Examples:

      jointscope reprocess --robot cell4-r2

      jointscope reprocess --robot cell4-r2 --broker redis://127.0.0.1:6379/0 --json

      jointscope reprocess --robot cell4-r2 --plan plan-2027.toml --replace
    """
    if not robot:
        raise ConfigError("give the robot: --robot ID")
    _server()
    from jointscope.monitor import service
    from jointscope.server import jobs
    from jointscope.server.tasks import create_celery, send

    config = _config(db_url=db, broker_url=broker, upload_dir=upload_dir, plan_file=plan,
                     queue=queue)
    store = service.open_store(config.db_url)
    store.check_schema()
    new_plan = None
    if replace:
        from jointscope.plan import TestPlan

        new_plan = (config.plan() or TestPlan()).to_dict()
        stale = jobs.stale_tests(store, robot, new_plan)
        if stale and not yes and not typer.confirm(
                f"Delete {len(stale)} test(s) of {robot} analysed under another plan (and the "
                "baselines made from them) to analyse them again?", err=True):
            raise typer.Exit(1)
    result = jobs.reprocess_jobs(store, robot, replace_plan=new_plan)
    queued = result.jobs
    if result.replaced_tests:
        baselines = (f"; baselines {', '.join(map(str, result.deleted_baselines))} deleted: "
                     "set them again from the re-analysed healthy tests"
                     if result.deleted_baselines else "")
        note(f"{len(result.replaced_tests)} test(s) of {robot} replaced{baselines}")
    if not queued:
        _info(f"robot {robot} has no stored uploads")
        return
    if config.broker_url:
        app = create_celery(config)
        for info in queued:
            try:
                send(app, info.id)
            except JointscopeError as exc:
                jobs.mark_failed(store, info.id, str(exc))
                raise
        if json_out:
            render.print_json({"robot": robot, "queued": [i.id for i in queued]})
        else:
            _info(f"{len(queued)} uploads of {robot} queued again")
        return
    failed = 0
    for info in queued:
        done = jobs.process(store, config, info.id)
        failed += done is not None and done.status == "failed"
        _job_line(done.to_dict() if done else {"job": info.id, "status": "missing"}, json_out)
    if failed:
        raise typer.Exit(2)


def _job_line(job: dict[str, Any], json_out: bool, name: str | None = None) -> None:
    """One line per finished job: the test and its level, or the error."""
    head = {"file": name} if name else {}
    if json_out:
        render.print_json_line({**head, **job})
        return
    label = name or f"job {job['job']}"
    if job.get("status") == "done":
        o = job["outcome"]
        level = o["level"] or "no baseline yet"
        where = f", {o['fault_kind'] or 'change'} at {o['located_joint']}" \
            if o.get("located_joint") else ""
        again = " (stored before)" if o.get("duplicate") else ""
        result_line(f"{label}: test {o['test']}{again}, level {level}{where}")
    elif job.get("status") in ("queued", "running"):
        result_line(f"{label}: job {job['job']} {job['status']} (see /api/v1/jobs/"
                    f"{job['job']})")
    else:
        error_line(f"{label}: {job.get('error') or job.get('status')}")


# -- tokens ------------------------------------------------------------------------------------


def token_create(
    role: Annotated[str, typer.Option("--role", help="robot, viewer, engineer or admin.")],
    robot: Annotated[str | None, typer.Option(
        "--robot", metavar="ID", help="The robot a robot token uploads for.")] = None,
    name: Annotated[str, typer.Option("--name", help="Who or what holds it.")] = "",
    db: DbOption = None,
    json_out: JsonOption = False,
) -> None:
    """Create an API token and print it, once (only its hash is stored).

      jointscope token create --role admin --name "maintenance office"

      jointscope token create --role robot --robot cell4-r2 --name "cell 4 PC"
    """
    _server()
    from jointscope.monitor import service
    from jointscope.server import auth

    new = auth.create_token(service.open_store(db), role, robot, name)
    if json_out:
        render.print_json({**new.info.to_dict(), "token": new.token})
        return
    result_line(new.token)
    note(f"token {new.info.id} ({role}{' for ' + robot if robot else ''}) created; it is "
         "shown this once: keep it in the client's secret store")


def token_list(
    db: DbOption = None,
    json_out: JsonOption = False,
) -> None:
    """The tokens: id, prefix, role, robot, name, created, revoked (never a token).

      jointscope token list --json
    """
    _server()
    from jointscope.monitor import service
    from jointscope.server import auth

    tokens = auth.list_tokens(service.open_store(db))
    if json_out:
        render.print_json({"tokens": [t.to_dict() for t in tokens]})
        return
    from rich.table import Table

    table = Table("id", "prefix", "role", "robot", "name", "created", "revoked")
    for t in tokens:
        table.add_row(str(t.id), t.prefix, t.role, t.robot or "", t.name,
                      t.created_at.strftime("%Y-%m-%d %H:%M"),
                      t.revoked_at.strftime("%Y-%m-%d %H:%M") if t.revoked_at else "")
    ui.out.print(table)


def token_revoke(
    token_id: Annotated[int, typer.Argument(help="The token's id (see 'token list').")],
    db: DbOption = None,
    json_out: JsonOption = False,
) -> None:
    """Revoke a token; requests with it get 401 from now on.

      jointscope token revoke 3
    """
    _server()
    from jointscope.monitor import service
    from jointscope.server import auth

    info = auth.revoke_token(service.open_store(db), token_id)
    if json_out:
        render.print_json(info.to_dict())
    else:
        _info(f"token {info.id} ({info.role}) revoked")


# -- the uploader ------------------------------------------------------------------------------


def upload(
    server: Annotated[str, typer.Option(
        "--server", envvar="JOINTSCOPE_SERVER", metavar="URL",
        help="The service, e.g. https://maint.example.com.")],
    token: Annotated[str, typer.Option(
        "--token", envvar="JOINTSCOPE_TOKEN", metavar="T",
        help="API token (better: set JOINTSCOPE_TOKEN, which ps does not show).")],
    robot: Annotated[str | None, typer.Option(
        "--robot", metavar="ID", help="Robot id (default: a robot token's robot).")] = None,
    excited_joint: Annotated[str | None, typer.Option(
        "--excited-joint", metavar="NAME", help="Where the recording does not say.")] = None,
    posture: Annotated[float | None, typer.Option(
        "--posture", metavar="DEG", help="Where the recording does not say.")] = None,
    recorded_at: Annotated[str | None, typer.Option(
        "--recorded-at", metavar="TIME", help="ISO 8601, where the recording does not say.")
    ] = None,
    new_config: Annotated[bool, _flag("--new-config", help="Accept a test configuration "
                                      "without a baseline yet.")] = False,
    spool: Annotated[Path | None, typer.Option(
        "--spool", metavar="DIR", help="Store-and-forward folder: files that cannot be sent "
        "now wait here and go first next time.")] = None,
    wait: Annotated[float, typer.Option(
        "--wait", metavar="S", help="Seconds to wait for each job's outcome (0: do not).")
    ] = 120.0,
    retries: Annotated[int, typer.Option(
        "--retries", min=0, metavar="N",
        help="Tries more while the server cannot take a file now (down, restarting, 5xx), "
             "1, 2, 4 … s apart; then the file is reported (and stays in --spool).")] = 3,
    json_out: Annotated[bool, _flag("--json", help="One JSON object per file (JSON Lines).")
                        ] = False,
    files: Annotated[list[Path] | None, typer.Argument(
        help="Recordings to upload (none: send what waits in --spool).")] = None,
) -> None:
    """Upload recordings to the fleet service and print each job's outcome.

    With --spool, each file is copied to the spool folder first and removed from it once
    the server has accepted it; a file the server cannot take now (network, 5xx) stays and
    is sent first by the next run, so nothing recorded is lost while the link is down.
    Files the server refuses (4xx: bad fields, unknown robot) are reported and not kept.
    Without files, sends what waits in the spool (a cron job's flush). Exit code 2 if any
    file failed. Examples:

      JOINTSCOPE_TOKEN=jst_... jointscope upload week07.h5 --server https://maint.example.com

      jointscope upload /data/new/*.h5 --server http://127.0.0.1:8000 --spool /var/spool/jointscope

      jointscope upload --server http://127.0.0.1:8000 --spool /var/spool/jointscope
    """
    if not files and spool is None:
        raise ConfigError("name the recordings to upload, or give --spool DIR to send what "
                          "waits there")
    _server()
    from jointscope.server import client

    fields = {"robot_id": robot, "excited_joint": excited_joint, "posture_deg": posture,
              "recorded_at": recorded_at, "new_config": new_config}
    failed = 0
    for result in client.upload_all(server, token, files or [], fields, spool=spool,
                                    wait=wait, retries=retries):
        failed += not result.ok
        if result.job is not None:
            _job_line(result.job, json_out, result.name)
        elif json_out:
            render.print_json_line({"file": result.name, "error": result.error,
                                    "spooled": result.spooled})
        else:
            kept = " (kept in the spool; sent next time)" if result.spooled else ""
            error_line(f"{result.name}: {result.error}{kept}")
    if failed:
        raise typer.Exit(2)
