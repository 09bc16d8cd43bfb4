"""Every test sees an empty user folder of its own: nothing a test saves reaches the real one, and no design a
user saved on this machine changes what a test resolves."""

import pytest


@pytest.fixture(autouse=True)
def _own_user_folder(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("MODBOT_USER_DIR", str(tmp_path_factory.mktemp("user")))
