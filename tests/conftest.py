"""Shared fixtures: the real scenes folder (VGTRAJ_REAL_DATA) and offline W&B."""

import os
from pathlib import Path

import pytest

os.environ.setdefault("WANDB_MODE", "offline")
os.environ.setdefault("WANDB_SILENT", "true")


@pytest.fixture(scope="session")
def real_data() -> Path:
    folder = os.environ.get("VGTRAJ_REAL_DATA")
    if not folder:
        pytest.skip("VGTRAJ_REAL_DATA is not set (CI sets it to ../shared/realdata)")
    path = Path(folder)
    if not path.is_dir():
        pytest.skip(f"VGTRAJ_REAL_DATA={folder} is not a folder")
    return path
