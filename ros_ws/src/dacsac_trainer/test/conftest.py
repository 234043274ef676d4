"""Test setup: one torch thread (the machine is shared), this directory importable, a small config."""

import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
torch.set_num_threads(1)


@pytest.fixture
def small_config():
    from dacsac_trainer.config import TrainConfig
    from toy_env import small_overrides

    return TrainConfig().with_overrides(small_overrides())
