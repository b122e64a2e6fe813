"""The geometric bound holds for every plan: it counts an obstacle only where no base position that
could pick or set down a task object stays reachable, and never exceeds the chain's own bound."""

import dataclasses

import pytest

from envs import bound
from envs import spec as specs

DOORWAY = specs.load("configs/problems/doorway.toml")


def with_object(sp, name, **changes):
    return dataclasses.replace(
        sp, objects=tuple(dataclasses.replace(o, **changes) if o.name == name else o for o in sp.objects)
    )


def test_a_crate_that_leaves_gaps_a_thin_arm_passes_is_not_counted_and_one_that_fills_the_door_is():
    b = bound.geometric_bound(DOORWAY)  # 0.3 m each side of the crate: too narrow for the base, not the arm
    assert (b.operations, b.task_objects, b.necessary) == (4, 2, ())
    filled = bound.geometric_bound(with_object(DOORWAY, "crate", size=(0.4, 1.1, 0.4)))
    assert (filled.operations, filled.necessary) == (6, ("crate",))
    assert filled.why["crate"].startswith("every base position that sets t")
    aside = bound.geometric_bound(
        with_object(with_object(DOORWAY, "crate", size=(0.4, 1.1, 0.4)), "crate", pose=(0.4, 0.4, 0.0))
    )
    assert aside.operations == 4  # out of the doorway it cuts nothing off


def test_a_task_object_already_in_its_region_costs_nothing():
    inside = with_object(DOORWAY, "t1", pose=(5.0, 2.0, 0.0))
    b = bound.geometric_bound(inside)
    assert (b.operations, b.task_objects) == (2, 1)


@pytest.mark.parametrize("name", ["doorway", "lookahead", "three_regions", "two_regions_blocked"])
def test_the_geometric_bound_never_exceeds_the_chains(name):
    sp = specs.load(f"configs/problems/{name}.toml")
    geometric, chain = bound.geometric_bound(sp), bound.lower_bound(sp)
    assert geometric.operations <= chain.operations
    assert set(geometric.necessary) <= set(chain.necessary)
