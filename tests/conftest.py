import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture
def no_leaks():
    """Fails a hardware test that leaves SDK/camera threads or piper_sdk singletons behind."""
    from tactilereflex_gym.testing.piper_fixtures import leaked_threads, live_threads, sdk_singletons

    before = live_threads()
    yield
    assert leaked_threads(before) == []
    assert sdk_singletons() == []
