import pytest


@pytest.fixture(autouse=True)
def _resolver(monkeypatch):
    """Until ``solver.run`` lands on this branch, cases are hashed as validated (not resolved)."""
    try:
        import solver.run  # noqa: F401
    except ImportError:
        monkeypatch.setattr("service.cases.resolve", lambda case: case)
