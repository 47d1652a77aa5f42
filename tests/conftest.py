import pytest

import twintune as tt


@pytest.fixture(scope="session")
def twin() -> tt.Twin:
    return tt.Twin()


@pytest.fixture(scope="session")
def default_ref() -> tt.Reference:
    return tt.references.default()


@pytest.fixture(scope="session")
def short_ref() -> tt.Reference:
    """A short reference with reversals from standstill and at feed (about 0.8 s)."""
    return tt.references.reversal_test(cycles=1)


@pytest.fixture(scope="session")
def paper_gains() -> dict[str, tt.Gains]:
    return {name: tt.Gains.preset(name) for name in ("paper-ft", "paper-gwo")}
