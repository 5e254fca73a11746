"""The API against its own OpenAPI description (schemathesis): for every operation, requests
generated from the schema — valid and invalid — never get a 5xx, and every response has a
documented status, content type and body schema.

The app runs in process (ASGI) on an SQLite store with the twin robot, a baseline and its
in-process worker; requests carry an admin token (every operation is reachable; the
authorisation matrix is tests/server/test_auth.py's). Bounded: ``EXAMPLES`` per operation
(40; ``JOINTSCOPE_SCHEMA_EXAMPLES=300`` for a longer run).
"""

import os

import pytest

pytest.importorskip("fastapi", reason="the fleet service needs the 'server' extra")
schemathesis = pytest.importorskip("schemathesis",
                                   reason="the schema test needs schemathesis (test extra)")

from hypothesis import HealthCheck, given, settings  # noqa: E402
from schemathesis.checks import not_a_server_error  # noqa: E402
from schemathesis.specs.openapi.checks import (  # noqa: E402
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from jointscope.monitor import service  # noqa: E402

from .conftest import bearer  # noqa: E402

EXAMPLES = int(os.environ.get("JOINTSCOPE_SCHEMA_EXAMPLES", "40"))
CHECKS = [not_a_server_error, status_code_conformance, content_type_conformance,
          response_schema_conformance]


@pytest.fixture
def api(db, config, tokens, recordings):
    """The app (with its worker running), its schema as schemathesis reads it, and the
    admin token's headers."""
    from fastapi.testclient import TestClient

    from jointscope.server.app import create_app

    ids = [service.ingest_file(db, p, robot_id="twin-1", new_config=True).test
           for p in recordings[:3]]
    service.set_baseline(db, "twin-1", ids[:2])
    app = create_app(config, store=db)
    with TestClient(app):  # the lifespan: the in-process worker runs
        yield schemathesis.openapi.from_asgi("/api/v1/openapi.json", app), bearer(
            tokens["admin"])


@pytest.mark.slow
def test_every_operation_answers_as_its_schema_says(api):
    # The operations one by one, each with its own Hypothesis run (schemathesis's pytest
    # plugin cannot take a fixture's schema under this pytest: its lazy loader fails).
    schema, headers = api
    operations = [result.ok() for result in schema.get_all_operations()]
    assert len(operations) >= 15  # every route of the API is in the schema
    for operation in operations:
        @given(case=operation.as_strategy())
        @settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
                  suppress_health_check=list(HealthCheck))
        def check(case):
            case.call_and_validate(headers=headers, checks=CHECKS)

        check()
