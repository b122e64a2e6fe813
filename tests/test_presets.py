"""Each VOOT preset and sequence search's default replay, draw for draw, what they did when the
planners' configuration was recorded (`tests/presets_replay.py`, `tests/data/presets.json`)."""

import json

import numpy as np
import presets_replay
import pytest

RECORDED = json.loads(presets_replay.RECORD.read_text())


@pytest.mark.parametrize("case", sorted(RECORDED))
def test_each_preset_replays_its_recorded_search_draw_for_draw(case):
    name, planner = case.split("/")
    got, want = presets_replay.run(name, planner), RECORDED[case]
    assert got["num_evaluations"] == want["num_evaluations"]
    np.testing.assert_allclose(got["kappa"], want["kappa"], atol=2e-5)
    np.testing.assert_allclose(got["history"], want["history"], rtol=1e-6)
    assert got["best_return"] == pytest.approx(want["best_return"], rel=1e-6)
    assert len(got["best_plan"]) == len(want["best_plan"])
