import signal

import pytest


@pytest.fixture(autouse=True)
def _restore_sigterm():
    """MCAPLogger installs a SIGTERM -> SystemExit handler; keep it out of the other tests."""
    previous = signal.getsignal(signal.SIGTERM)
    yield
    signal.signal(signal.SIGTERM, previous)
