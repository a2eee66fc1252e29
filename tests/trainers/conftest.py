"""The trainer tests' settings; their sessions (``patch_session``, ``full_session``, ``refs``,
``full_refs``) are shared by every test directory and live in tests/conftest.py."""

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True, scope="session")
def _one_thread():
    import torch

    torch.set_num_threads(1)
