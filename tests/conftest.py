import os
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent / "data"
SHARED = Path(os.environ.get("JOINTSCOPE_SHARED_DATA")
              or Path(__file__).resolve().parents[2] / "shared" / "data")


class RealData:
    """Real-data files: those shipped in tests/data first, then the shared data folder."""

    def __truediv__(self, name: str) -> Path:
        for root in (HERE, SHARED):
            if (root / name).exists():
                return root / name
        pytest.skip(f"{name} is not shipped with the tests (no licence to redistribute; "
                    f"tests/data/README.md) and the shared data folder {SHARED} has no copy")


@pytest.fixture(scope="session")
def shared_data() -> RealData:
    return RealData()


#: Modules whose tests are long as a whole (real servers and workers, browsers, kill -9
#: runs, generated corpora, fuzzing, the thesis-rig simulations): marked ``slow`` here, so
#: that ``pytest -m "not slow"`` is the quick run. CI runs everything.
SLOW_MODULES = {
    "tests/server/test_celery.py", "tests/server/test_dashboard.py",
    "tests/server/test_dashboard_flow.py", "tests/workflows/test_serve.py",
    "tests/server/test_alerts.py", "tests/server/test_client.py",
    "tests/monitor/test_kill.py", "tests/monitor/test_manage.py",
    "tests/badinput/test_corpus.py", "tests/badinput/test_ingest.py",
    "tests/sim/test_thesis_findings.py", "tests/test_docs_controllers.py",
    "tests/io/test_untrusted.py", "tests/report/test_html.py",
    "tests/badinput/test_outputs.py",
}


def pytest_collection_modifyitems(config, items):
    root = Path(__file__).resolve().parents[1]
    for item in items:
        if Path(item.fspath).resolve().relative_to(root).as_posix() in SLOW_MODULES \
                or "tests/fuzz/" in Path(item.fspath).as_posix():
            item.add_marker(pytest.mark.slow)
