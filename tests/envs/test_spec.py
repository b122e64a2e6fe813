import copy
import tomllib
from pathlib import Path

import numpy as np
import pytest

from envs import spec

ROOT = Path(__file__).resolve().parents[2]
TWO_ROOMS = ROOT / "configs" / "problems" / "two_rooms.toml"


def raw():
    with open(TWO_ROOMS, "rb") as f:
        return tomllib.load(f)


def test_the_shipped_problems_load():
    for path in sorted((ROOT / "configs" / "problems").glob("*.toml")):
        s = spec.load(path)
        assert s.task and s.objects and s.name
    s = spec.load(TWO_ROOMS)
    assert s.obstacles == ("crate",)
    assert s.task[0].region == "shelf" and s.task[0].objects == ("b1", "b2") and not s.task[0].ordered
    assert s.connecting[0].between == ("west", "shelf")


def edited(path, value):
    """The two-rooms tables with one entry changed (`path` of keys and indices)."""
    data = copy.deepcopy(raw())
    node = data
    for key in path[:-1]:
        node = node[key]
    if value is None:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return data


@pytest.mark.parametrize(
    "path, value, message",
    [
        (("task", 0, "region"), "kitchen", r"task\[0\]\.region: unknown region 'kitchen'"),
        (("task", 0, "objects"), ["b1", "ghost"], r"task\[0\]\.objects: unknown object 'ghost'"),
        (("objects", 1, "pose"), [2.05, 0.85, 0.0], r"objects\[0\] 'b1' and objects\[1\] 'b2': start poses overlap"),
        (("objects", 0, "size"), [2.0, 2.0, 0.3], r"task\[0\]\.objects: 'b1' .* larger than region 'shelf'"),
        (("objects", 0, "pose"), [7.0, 0.8, 0.0], r"objects\[0\] 'b1': the start pose leaves the workspace"),
        (("objects", 0, "pose"), [3.0, 1.0, 0.0], r"objects\[0\] 'b1': the start pose overlaps wall 'divider_south'"),
        (("robot", "start"), [2.0, 0.8, 0.0], r"objects\[0\] 'b1' and robot.start: start poses overlap"),
        (("regions", "shelf", "hi"), [4.0, 1.6], r"regions\.shelf: lo .* must be below hi"),
        (("regions", "shelf", "hi"), [6.5, 1.6], r"regions\.shelf: .* leaves the workspace"),
        (("connecting", 0, "between"), ["west", "attic"], r"connecting\[0\]\.between: expected two region names"),
        (("objects", 0, "colour"), "red", r"objects\[0\]: unknown key\(s\) \['colour'\]"),
        (("objects", 0, "size"), [0.3, -0.3, 0.3], r"objects\[0\]\.size: sizes must be positive"),
        (("robot", "reach"), 0.9, r"robot\.reach: 0\.9 must be in \(0, footprint length 0\.5\]"),
        (("task",), [], r"task: expected an ordered array"),
        (("workspace",), None, r"missing key\(s\) \['workspace'\]"),
    ],
)
def test_bad_specs_name_the_entry(path, value, message):
    with pytest.raises(ValueError, match=message):
        spec.parse(edited(path, value))


def test_an_object_twice_in_the_task_and_a_duplicate_name_fail():
    data = raw()
    data["task"].append({"region": "west", "objects": ["b1"]})
    with pytest.raises(ValueError, match=r"task\[1\]\.objects: 'b1' appears twice"):
        spec.parse(data)
    data = raw()
    data["objects"][2]["name"] = "b1"
    with pytest.raises(ValueError, match=r"objects\[2\]\.name: 'b1' must be a unique"):
        spec.parse(data)


def test_a_long_thin_object_fits_diagonally():
    data = raw()
    data["regions"]["shelf"] = {"lo": [4.6, 0.2], "hi": [5.6, 1.2]}
    data["objects"][0]["size"] = [1.2, 0.05, 0.3]
    data["objects"][0]["pose"] = [1.4, 0.8, 0.0]
    assert spec.parse(data).objects[0].size[0] == 1.2


def test_missing_and_broken_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        spec.load(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("workspace = [")
    with pytest.raises(ValueError, match="not valid TOML"):
        spec.load(bad)


def test_overlap_of_boxes_is_overlap_of_their_corners():
    rng = np.random.default_rng(0)
    ca, cb = rng.uniform(0, 2, (400, 1, 2)), rng.uniform(0, 2, (1, 30, 2))
    ya, yb = rng.uniform(-np.pi, np.pi, (400, 1)), rng.uniform(-np.pi, np.pi, (1, 30))
    ha, hb = rng.uniform(0.05, 0.4, (400, 1, 2)), rng.uniform(0.05, 0.4, (1, 30, 2))
    yb[0, :10] = ya[:10, 0]  # faces that touch, turned alike
    along = np.stack([np.cos(ya[:10, 0]), np.sin(ya[:10, 0])], -1)
    cb[0, :10] = ca[:10, 0] + along * (ha[:10, 0, :1] + hb[0, :10, :1])
    expected = spec.overlap(spec.corners(ca, ya, ha), spec.corners(cb, yb, hb))
    got = spec.overlap_boxes(ca, ya, ha, cb, yb, hb)
    np.testing.assert_array_equal(got, expected)
    assert 0.02 < got.mean() < 0.5


def test_the_ten_object_specs_are_at_the_scale_they_claim():
    for name in ("warehouse_orders", "warehouse_vault", "warehouse_shared"):
        s = spec.load(ROOT / "configs" / "problems" / f"{name}.toml")
        assert sum(len(g.objects) for g in s.task) >= 10 and len(s.task) >= 3 and len(s.obstacles) >= 8, name
        assert (ROOT / "configs" / "planning" / f"spec_{name}.toml").exists()
        assert (ROOT / "benchmarks" / "specs" / f"plan-{name}.png").exists()
    orders = spec.load(ROOT / "configs" / "problems" / "warehouse_orders.toml")
    assert {g.ordered for g in orders.task} == {True, False}  # an ordered and an unordered region
