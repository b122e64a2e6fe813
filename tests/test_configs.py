"""Every shipped config validates against its schema (a typo in one fails here, not in a user's run)."""
from pathlib import Path

import pytest

from experiments.blackbox import BlackboxConfig
from experiments.config import from_dict, read

CONFIGS = sorted((Path(__file__).parent.parent / "configs" / "blackbox").glob("*.toml"))


@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_shipped_blackbox_configs_validate(path):
    cfg = from_dict(BlackboxConfig, read(path))
    assert cfg.methods and cfg.budget >= 1
