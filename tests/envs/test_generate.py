"""Generated specs: the same seed gives the same spec, every one validates, and its witness holds — its
placements fit their regions clear of each other, the walls and the lanes, its crates have parking, and
no plan of fewer operations than the geometric bound exists while the witness's is no shorter."""

import tomllib

import pytest

from envs import bound, generate
from envs import spec as specs
from experiments import cli


def test_the_same_seed_gives_the_same_spec_and_another_seed_another():
    assert generate.generate(7, 10) == generate.generate(7, 10)
    assert generate.generate(7, 10)[0] != generate.generate(8, 10)[0]


@pytest.mark.parametrize("objects", [3, 5, 10, 20, 30])
def test_generated_specs_validate_and_their_witnesses_hold(objects):
    kinds = set()
    for seed in range(12 if objects <= 10 else 4):
        raw, witness = generate.generate(seed, objects)
        generate.check(raw, witness)
        sp = specs.parse(tomllib.loads(generate.to_toml(raw)))  # the file says what the dict says
        assert sum(len(g.objects) for g in sp.task) == objects and len(witness.placements) == objects
        assert bound.geometric_bound(sp).operations <= witness.operations
        kinds |= {witness.tightness, *(g.ordered for g in sp.task)}
    assert {True, False} <= kinds or objects > 10  # a spread of what seeds choose


def test_a_witness_that_does_not_fit_is_refused():
    raw, witness = generate.generate(0, 5)
    name, pose = next(iter(witness.placements.items()))
    moved = {**witness.placements, name: (pose[0] - 2.0, pose[1], pose[2])}  # out of its region, into the lane
    with pytest.raises(ValueError, match=f"witness: {name} at .* leaves region"):
        generate.check(raw, generate.Witness(moved, witness.parking, witness.blocking, witness.tightness))


def test_gtamp_generate_writes_a_problem_file_the_loader_reads(tmp_path, capsys):
    out = tmp_path / "gen.toml"
    assert cli.main(["generate", "--seed", "4", "--objects", "6", "--out", str(out)]) == 0
    assert "6 task objects" in capsys.readouterr().out
    assert specs.load(out).name == "generated-4-6"
    assert cli.main(["generate", "--seed", "4", "--objects", "2", "--out", str(out)]) == 2
    assert "objects must be an integer in [3, 30], got 2" in capsys.readouterr().err
