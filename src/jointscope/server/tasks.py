"""The Celery side: the application the API sends jobs through and the workers run.

Delivery is at-least-once: a message is acknowledged only after its job has run
(``task_acks_late``), a worker process that dies mid-job has its message put back
(``task_reject_on_worker_lost``), and each worker process takes one message at a time
(``worker_prefetch_multiplier = 1``), so a lost worker holds back no other jobs. Running a
job twice is harmless (:mod:`jointscope.server.jobs`). No result backend: a job's state and
outcome are in the database, where every front end reads them.
"""

from __future__ import annotations

import logging
import os
import uuid

from celery import Celery

from jointscope.monitor.store import Store, masked_url
from jointscope.server import jobs
from jointscope.server.config import ServerConfig
from jointscope.server.errors import Unavailable

log = logging.getLogger("jointscope.server")

TASK_NAME = "jointscope.process_job"
#: A job whose run raised past its own error handling (the database went away) is tried
#: again this often, this many seconds apart.
RETRIES, RETRY_DELAY = 20, 30


def create_celery(config: ServerConfig) -> Celery:
    """The Celery application of a deployment (the same in the API and in the workers)."""
    app = Celery("jointscope", broker=config.broker_url, set_as_current=False)
    app.conf.update(
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        worker_prefetch_multiplier=1,
        task_serializer="json",
        accept_content=["json"],
        task_ignore_result=True,
        task_default_queue=config.queue,
        broker_connection_retry_on_startup=True,
        broker_connection_timeout=5,
        # Redis only: a job taken but not acknowledged goes to another worker after the
        # visibility timeout; the workers look for such jobs every quarter of it (at most
        # every 10 s), not kombu's default of every 100 s.
        broker_transport_options={
            "visibility_timeout": config.visibility_timeout,
            "unacked_restore_interval": max(1, min(10, int(config.visibility_timeout / 4))),
            "unacked_restore_throttle": 1},
        worker_hijack_root_logger=False,
    )
    stores: dict[int, Store] = {}

    def store() -> Store:
        # One engine per process: a prefork child must not use connections of its parent.
        pid = os.getpid()
        if pid not in stores:
            stores[pid] = Store(config.db_url)
        return stores[pid]

    @app.task(name=TASK_NAME, bind=True, max_retries=RETRIES)
    def process_job(self, job_id: str) -> None:
        try:
            jobs.process(store(), config, job_id)
        except Exception as exc:
            log.exception("job %s: will be tried again in %d s", job_id, RETRY_DELAY)
            raise self.retry(exc=exc, countdown=RETRY_DELAY) from None

    return app


def send(app: Celery, job_id: str) -> None:
    """Queue a job; Unavailable if the broker does not answer."""
    try:
        app.send_task(TASK_NAME, args=[job_id], queue=app.conf.task_default_queue, retry=True,
                      retry_policy={"max_retries": 2, "interval_start": 0.2,
                                    "interval_step": 0.5})
    except Exception as exc:  # kombu's errors differ by transport
        log.warning("job %s: broker unreachable: %s", job_id, exc.__class__.__name__)
        raise Unavailable(f"the job broker at {masked_url(app.conf.broker_url)} does not "
                          f"answer; the upload is stored: once the broker is back, "
                          f"'jointscope reprocess' queues it again") from None


def run_worker(config: ServerConfig, concurrency: int = 1, loglevel: str = "INFO") -> None:
    """Run a Celery worker of the deployment in this process (until it is stopped)."""
    Store(config.db_url).check_schema()  # a clear error now, not at the first job
    config.plan()  # likewise for a bad --plan
    app = create_celery(config)
    app.worker_main(["worker", f"--concurrency={concurrency}", f"--loglevel={loglevel}",
                     "--without-gossip", "--without-mingle", "-Q", config.queue,
                     f"--hostname=jointscope-{uuid.uuid4().hex[:8]}@%h"])


__all__ = ["TASK_NAME", "create_celery", "run_worker", "send"]
