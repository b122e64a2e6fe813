"""The planners' configs are made of small parts, each checking itself; flat names and parts build
the same config, and both planners share the parts and their defaults."""

import dataclasses
import inspect
import re
from pathlib import Path

import pytest
from toy_problems import TwoStep

from gtamp_jax import parts, sequence_search, voot
from gtamp_jax.parts import DeadEnds, Expansion, Learned, Proposal, RootSwitch, Selection, Widening
from gtamp_jax.sequence_search import Bound, SequenceConfig
from gtamp_jax.voot import VOOTConfig

PARTS = (Proposal, Widening, Selection, Expansion, RootSwitch, DeadEnds, Learned, Bound)


@pytest.mark.parametrize("cls", [VOOTConfig, SequenceConfig, *PARTS], ids=lambda c: c.__name__)
def test_each_config_is_small_and_says_why_in_under_twenty_lines(cls):
    limit = 10 if cls in (VOOTConfig, SequenceConfig) else 8
    assert len(dataclasses.fields(cls)) <= limit
    assert len((inspect.getdoc(cls) or "").splitlines()) < 20


def test_flat_names_and_parts_build_the_same_config():
    flat = VOOTConfig.of(omega=0.3, widening="reevaluate", w=3.0, c=0.5, dead_end=4, batch=8)
    built = VOOTConfig(
        batch=8,
        proposal=Proposal(omega=0.3),
        widening=Widening(kind="reevaluate", w=3.0),
        selection=Selection(c=0.5),
        dead_ends=DeadEnds(after=4),
    )
    assert flat == built
    assert VOOTConfig.of(widening=Widening(kind="reevaluate")) == VOOTConfig.of(widening="reevaluate")
    assert flat.options() == {"batch": 8, "omega": 0.3, "widening": "reevaluate", "w": 3.0, "c": 0.5, "dead_end": 4}


@pytest.mark.parametrize("name", sorted(voot.PRESETS))
def test_a_preset_is_the_default_config_with_its_options(name):
    config = voot.PRESETS[name]
    config.validate()
    assert VOOTConfig.of(**config.options()) == config
    assert voot.preset(name, batch=4) == dataclasses.replace(config, batch=4)


def test_a_misspelt_option_names_the_nearest_flat_name_or_part():
    with pytest.raises(TypeError, match=re.escape("voot.search: unknown option 'omgea' (did you mean 'omega'?)")):
        voot.search(TwoStep(), 10, omgea=0.3)
    with pytest.raises(TypeError, match=re.escape("unknown option 'proposals' (did you mean 'proposal'?)")):
        VOOTConfig.of(proposals=Proposal())
    with pytest.raises(TypeError, match=re.escape("sequence search: unknown option 'form'")):
        SequenceConfig.of(form="optimistic")  # sequence search never reads it: it has no flat name there


def test_a_part_wrongly_set_is_named_by_its_flat_name():
    with pytest.raises(ValueError, match=re.escape("VOOT: proposer must be 'voo', 'uniform', 'doo' or 'randdoo'")):
        VOOTConfig(proposal=Proposal(kind="cma")).validate()  # pyright: ignore[reportArgumentType]
    with pytest.raises(ValueError, match=re.escape("VOOT: w=3.0 has no effect with widening='seed'")):
        VOOTConfig(widening=Widening(w=3.0)).validate()
    with pytest.raises(ValueError, match=re.escape("sequence search: form='optimistic' has no effect with")):
        SequenceConfig(proposal=Proposal(form="optimistic", first_level=0, restart=0)).validate()
    with pytest.raises(ValueError, match=re.escape("sequence search: proposer must be 'voo', got 'uniform'")):
        SequenceConfig(proposal=Proposal(kind="uniform")).validate()


def test_both_planners_share_the_parts_and_differ_only_where_their_default_composition_says():
    a, b = VOOTConfig(), SequenceConfig()
    names_a, names_b = parts.flat_names(a), parts.flat_names(b)
    shared = sorted(set(names_a) & set(names_b))
    for name in shared:
        part_a, part_b = names_a[name][0], names_b[name][0]
        if part_a and part_b:  # one part type, one set of defaults
            assert type(getattr(a, part_a)) is type(getattr(b, part_b)) or name == "lam"

    def value(config, where):
        part, field = where
        return getattr(getattr(config, part) if part else config, field)

    differ = {n for n in shared if value(a, names_a[n]) != value(b, names_b[n])}
    assert differ == {"batch", "first_level", "restart", "dead_end", "dead_end_scale", "lam"}
    assert b.proposal == Proposal(first_level=0, restart=0) and b.dead_ends == DeadEnds(after=8, scale=16.0)


def test_sequence_search_takes_the_same_parts():
    config = SequenceConfig.of(omega=0.2, lam=0.5, dead_end=4, batch=4)
    assert config.proposal.omega == 0.2 and config.bound.lam == 0.5 and config.dead_ends.after == 4
    res = sequence_search.search(TwoStep(), 40, seed=0, config=config)
    again = sequence_search.search(TwoStep(), 40, seed=0, omega=0.2, lam=0.5, dead_end=4, batch=4)
    assert res.best_return == again.best_return and res.num_evaluations == again.num_evaluations


def test_every_option_is_set_by_a_shipped_config_a_benchmark_or_another_test():
    root = Path(__file__).resolve().parent.parent
    generic = {"test_parts.py", "test_presets.py", "presets_replay.py"}  # these name every option alike
    files = [*root.glob("configs/**/*.toml"), *root.glob("experiments/*.py")]
    files += [p for p in root.glob("tests/**/*.py") if p.name not in generic]
    text = "\n".join(p.read_text() for p in files)
    for config in (VOOTConfig(), SequenceConfig()):
        unused = [n for n in parts.flat_names(config) if not re.search(rf"\b{n}\s*=|[\"']{n}[\"']", text)]
        assert not unused, f"{type(config).__name__} options no config, benchmark or test sets: {unused}"
