"""Every shipped config validates against its schema (a typo in one fails here, not in a user's run)."""

import dataclasses
from pathlib import Path

import pytest

from experiments.blackbox import BlackboxConfig
from experiments.config import from_dict, read
from experiments.planning import PlanningConfig

ROOT = Path(__file__).parent.parent / "configs"
SCHEMAS = {"blackbox": BlackboxConfig, "planning": PlanningConfig}
CONFIGS = sorted(p for kind in SCHEMAS for p in (ROOT / kind).rglob("*.toml"))  # problems/: tests/envs/test_spec.py


@pytest.mark.parametrize("path", CONFIGS, ids=[str(p.relative_to(ROOT).with_suffix("")) for p in CONFIGS])
def test_shipped_configs_validate(path):
    raw = read(path)
    assert raw["kind"] == path.relative_to(ROOT).parts[0]
    cfg = from_dict(SCHEMAS[raw["kind"]], raw)
    assert cfg.methods and cfg.budget >= 1


LEARNING = sorted((ROOT / "learning").glob("*.toml"))


@pytest.mark.parametrize("path", LEARNING, ids=[p.stem for p in LEARNING])
def test_shipped_training_configs_validate_with_disjoint_instances(path):
    from experiments.learning import TrainRunConfig

    cfg = from_dict(TrainRunConfig, read(path))
    assert not set(cfg.collect.train_instances) & set(cfg.collect.val_instances)
    assert max(cfg.collect.train_instances + cfg.collect.val_instances) < 1001  # benchmarks evaluate from 1001


SWEEPS = sorted((ROOT / "sweeps").glob("*.toml"))


@pytest.mark.parametrize("path", SWEEPS, ids=[p.stem for p in SWEEPS])
def test_shipped_sweeps_expand_to_valid_runs(path):
    from experiments import sweep

    jobs, table = sweep.jobs(read(path))
    assert jobs and len({j.key for j in jobs}) == len(jobs) and table["params"]


@pytest.mark.parametrize("field", ["retries", "backtrack"])
def test_a_spec_chain_count_below_zero_is_refused_naming_its_field(field):
    from experiments.config import ConfigError

    raw = read(ROOT / "planning/spec_lookahead.toml")
    raw["problem"][field] = -1
    with pytest.raises(ConfigError, match=rf"problem\.{field}: must be an integer >= 0, got -1"):
        from_dict(PlanningConfig, raw)


def test_a_problem_table_follows_its_domains_schema_and_names_only_that_domains_keys():
    from experiments.config import ConfigError
    from experiments.problems import DOMAINS, PackingConfig, SyntheticConfig, problem_config

    packing = problem_config(domain="packing", layout="tight", num_small=3, num_big=0)
    assert isinstance(packing, PackingConfig) and packing.with_instance(4).instance == 4
    chain = problem_config(domain="synthetic", dim=3, horizon=2)
    assert isinstance(chain, SyntheticConfig) and chain.with_instance(4) is chain  # one problem, no instances
    assert chain.resolved() == {"domain": "synthetic", "objective": "griewank", "dim": 3, "horizon": 2, "discount": 1.0}
    with pytest.raises(
        ConfigError, match=r"problem.layout: unknown key of the fetching domain; allowed: domain, engine"
    ):
        problem_config(domain="fetching", spec="configs/problems/fetch_house.toml", layout="tight")
    with pytest.raises(ConfigError, match=r"problem.per_node: must be an integer >= 1, got 0"):
        problem_config(domain="packing", per_node=0)
    with pytest.raises(ConfigError, match=r"problem.domain: required key is missing; domains are synthetic"):
        problem_config(dim=3)
    for name, schema in DOMAINS.items():  # each schema holds its own keys, and `domain` first
        assert [f.name for f in dataclasses.fields(schema)][0] == "domain" and schema().domain == name
