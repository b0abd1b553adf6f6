"""Data layer of the trainers: LeRobot source checks, feature selection, splits, FK features."""

import json

import mujoco
import numpy as np
import pytest

from torch_it2pf.data.derived import ForwardKinematicsFeature
from torch_it2pf.data.selection import column_labels, resolve_selection, select_columns
from torch_it2pf.data.source import LeRobotSource
from torch_it2pf.data.splits import DatasetSplit, Segment, split_dataset, validation_folds

PANDA = "torch_it2pf/sim/assets/panda.xml"
FEATURES = {
    "observation.state": {"dtype": "float32", "shape": (14,), "names": None},
    "observation.leader_ee": {
        "dtype": "float32",
        "shape": (5,),
        "names": ["x", "y", "z", "roll", "theta"],
    },
    "observation.follower_ee": {"dtype": "float32", "shape": (3,), "names": ["x", "y", "z"]},
}


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    """3 episodes of 40, 30, 50 frames at 50 fps; state[t, k] = 100 e + t + k / 100 in episode e."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tmp_path_factory.mktemp("lerobot") / "tiny"
    ds = LeRobotDataset.create(
        repo_id="test/tiny",
        fps=50,
        features={
            "observation.state": {"dtype": "float32", "shape": (4,), "names": None},
            "action": {"dtype": "float32", "shape": (2,), "names": ["a", "b"]},
        },
        root=root,
        use_videos=False,
        video_backend="pyav",
    )
    for e, length in enumerate((40, 30, 50)):
        for t in range(length):
            state = 100 * e + t + np.arange(4) / 100
            ds.add_frame(
                {
                    "observation.state": state.astype(np.float32),
                    "action": np.array([e, t], dtype=np.float32),
                    "task": "t",
                }
            )
        ds.save_episode()
    ds.finalize()
    return root


def test_source_reads_episodes_and_whole_columns(tiny_dataset):
    source = LeRobotSource(tiny_dataset)
    assert source.fps == 50
    assert source.episodes == [Segment(0, 0, 40), Segment(1, 40, 70), Segment(2, 70, 120)]
    assert set(source.features) == {"observation.state", "action"}
    cols = source.read(["observation.state", "action"])
    e = np.repeat([0, 1, 2], [40, 30, 50])
    t = np.concatenate([np.arange(40), np.arange(30), np.arange(50)])
    expected = 100 * e[:, None] + t[:, None] + np.arange(4) / 100
    np.testing.assert_allclose(cols["observation.state"], expected, rtol=0, atol=1e-4)
    np.testing.assert_array_equal(cols["action"], np.stack([e, t], 1))


def test_source_rejects_missing_and_foreign_directories(tmp_path):
    missing = tmp_path / "nope"
    with pytest.raises(ValueError, match="does not exist"):
        LeRobotSource(missing)
    assert not missing.exists()  # LeRobot itself would have created it and gone to the Hub
    with pytest.raises(ValueError, match="not a LeRobot dataset.*info.json is missing"):
        LeRobotSource(tmp_path)
    (tmp_path / "meta").mkdir()
    (tmp_path / "meta" / "info.json").write_text(json.dumps({"codebase_version": "v2.1"}))
    with pytest.raises(ValueError, match="format v2.1.*v3"):
        LeRobotSource(tmp_path)
    (tmp_path / "meta" / "info.json").write_text(json.dumps({"codebase_version": "v3.0"}))
    with pytest.raises(ValueError, match="not finalised"):
        LeRobotSource(tmp_path)


def test_selection_by_names_slices_and_indices():
    sel = resolve_selection(
        "observation.leader_ee[x,y,z,theta],observation.state[7:14:3]", FEATURES
    )
    assert sel[0].indices == (0, 1, 2, 4) and sel[0].names == ("x", "y", "z", "theta")
    assert sel[1].indices == (7, 10, 13) and sel[1].names == ("7", "10", "13")
    assert resolve_selection(["observation.state[-1]"], FEATURES)[0].indices == (13,)
    full = resolve_selection("observation.follower_ee", FEATURES)[0]
    assert full.indices == (0, 1, 2) and full.spec == "observation.follower_ee[0:3]"
    columns = {
        "observation.leader_ee": np.arange(10.0).reshape(2, 5),
        "observation.state": np.arange(28.0).reshape(2, 14),
    }
    np.testing.assert_array_equal(
        select_columns(columns, sel), [[0, 1, 2, 4, 7, 10, 13], [5, 6, 7, 9, 21, 24, 27]]
    )
    both = resolve_selection("observation.leader_ee[x],observation.follower_ee[x,y]", FEATURES)
    assert column_labels(both) == ["observation.leader_ee.x", "observation.follower_ee.x", "y"]


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        (
            "observation.foo",
            r"unknown feature 'observation.foo'; available: observation.state \(14",
        ),
        ("observation.state[14]", r"index 14 is out of range for 14 elements \(valid -14..13\)"),
        ("observation.state[7:7]", r"selects no elements; the feature has 14"),
        (
            "observation.leader_ee[w]",
            r"no element named 'w'; its elements are x, y, z, roll, theta",
        ),
        ("observation.state[0:7", r"cannot parse feature selection"),
        ("observation.state[1,1]", r"selects element '1' of observation.state twice"),
        (
            "observation.state[3:99]",
            r"slice bound 99 is out of range for 14 elements \(valid -14..14\)",
        ),
        ("observation.state[-15:]", r"slice bound -15 is out of range"),
        ("observation.state[::0]", r"the slice step must not be 0"),
        ('"observation.state[0]', r"cannot parse feature selection .*quote a key"),
    ],
)
def test_selection_errors_name_the_fix(spec, message):
    with pytest.raises(ValueError, match=message):
        resolve_selection(spec, FEATURES)


def test_quoted_keys_with_commas_and_brackets_round_trip():
    features = {
        **FEATURES,
        "force[N],raw": {"dtype": "float32", "shape": (4,), "names": ["a", "b", "c", "d"]},
        "it's": {"dtype": "float32", "shape": (2,), "names": None},
    }
    sel = resolve_selection('"force[N],raw"[1:3] , observation.state[0],it\'s[1]', features)
    assert [(s.key, s.indices) for s in sel] == [
        ("force[N],raw", (1, 2)),
        ("observation.state", (0,)),
        ("it's", (1,)),
    ]
    assert [s.spec for s in sel] == [
        '"force[N],raw"[1:3]',
        "observation.state[0:1]",
        '"it\'s"[1:2]',
    ]
    assert resolve_selection([s.spec for s in sel], features) == sel
    assert resolve_selection("'force[N],raw'", features)[0].indices == (0, 1, 2, 3)
    assert resolve_selection("observation.state[-14:14]", features)[0].indices == tuple(range(14))


@pytest.mark.parametrize(
    ("info", "message"),
    [
        ("[1, 2]", "holds a list, not an object"),
        ("[" * 100_000 + "]" * 100_000, "is not JSON"),
        ('{"codebase_version": "v3.0", "fps": 0}', r"fps must be a positive number, got 0"),
        ('{"codebase_version": "v3.0", "fps": "50"}', r"fps must be a positive number, got '50'"),
        ('{"codebase_version": "v3.0", "fps": true}', r"fps must be a positive number, got True"),
    ],
)
def test_hostile_info_json_is_a_value_error(tiny_dataset, tmp_path, info, message):
    import shutil

    root = tmp_path / "tiny"
    shutil.copytree(tiny_dataset, root)
    (root / "meta" / "info.json").write_text(info)
    with pytest.raises(ValueError, match=message):
        LeRobotSource(root)


def test_fps_must_match_the_timestamps(tiny_dataset, tmp_path):
    import shutil

    root = tmp_path / "tiny"
    shutil.copytree(tiny_dataset, root)
    info = json.loads((root / "meta" / "info.json").read_text())
    info["fps"] = 10  # the frames are 1/50 s apart
    (root / "meta" / "info.json").write_text(json.dumps(info))
    with pytest.raises(
        ValueError,
        match=r"says fps = 10, but the timestamps advance by 0.02 s "
        r"per frame \(50 fps\)",
    ):
        LeRobotSource(root)


def _episodes(lengths):
    bounds = np.cumsum([0, *lengths])
    return [
        Segment(i, int(a), int(b))
        for i, (a, b) in enumerate(zip(bounds[:-1], bounds[1:], strict=True))
    ]


def test_episode_split_by_fraction_is_seeded_and_complete():
    episodes = _episodes([10] * 10)
    split = split_dataset(episodes, 100, test=0.2, val=0.1, seed=3)
    assert split == split_dataset(episodes, 100, test=0.2, val=0.1, seed=3)
    parts = [split.episodes(n) for n in ("train", "val", "test")]
    assert [len(p) for p in parts] == [7, 1, 2]
    assert sorted(sum(parts, [])) == list(range(10))
    assert split != split_dataset(episodes, 100, test=0.2, val=0.1, seed=4)
    assert DatasetSplit.from_dict(json.loads(json.dumps(split.to_dict()))) == split


def test_episode_split_by_lists_gives_the_rest_to_train():
    split = split_dataset(_episodes([10] * 5), 100, test_episodes=[4], val_episodes=[0])
    assert (split.episodes("train"), split.episodes("val"), split.episodes("test")) == (
        [1, 2, 3],
        [0],
        [4],
    )
    with pytest.raises(ValueError, match=r"names episode\(s\) \[7\].*episodes are \[0, 1, 2, 3"):
        split_dataset(_episodes([10] * 5), 100, test_episodes=[7])
    with pytest.raises(ValueError, match="overlap"):
        split_dataset(_episodes([10] * 5), 100, train_episodes=[0, 1], test_episodes=[1])
    with pytest.raises(ValueError, match="empty split: no training episode"):
        split_dataset(_episodes([10] * 2), 100, test_episodes=[0, 1])


def test_single_episode_is_split_in_time_with_a_gap():
    split = split_dataset([Segment(0, 0, 1000)], 50, test=0.2, val=0.1, gap_s=2.0)
    assert split.in_time and split.gap_frames == 100
    (train,), (val,), (test,) = split.train, split.val, split.test
    assert train.start == 0 and val.start == train.stop + 100 and test.start == val.stop + 100
    assert test.stop == 1000 and (len(val), len(test)) == (80, 160)
    assert "split in time with a gap of 2 s" in split.describe(50)
    with pytest.raises(ValueError, match="too few for a time split.*lower split.gap_s"):
        split_dataset([Segment(0, 0, 103)], 50, test=0.2, gap_s=2.0)


def test_validation_folds_leave_one_training_episode_out():
    split = split_dataset(_episodes([10] * 5), 100, test_episodes=[4])
    folds = validation_folds(split, 100, folds=3, seed=0)
    assert len(folds) == 3 and len({f.episodes("val")[0] for f in folds}) == 3
    for fold in folds:
        assert sorted(fold.episodes("train") + fold.episodes("val")) == [0, 1, 2, 3]
        assert fold.test == split.test
    (one,) = validation_folds(
        split_dataset([Segment(0, 0, 500)], 100, test=0.2), 100, fraction=0.25, gap_s=0.5
    )
    assert one.val[0].start == one.train[0].stop + 50 and one.test[0].start > one.val[0].stop


def test_fk_feature_matches_mujoco_site_position():
    feature = ForwardKinematicsFeature("left_ee", PANDA, "observation.state[7:14]", "ee", FEATURES)
    q = np.random.default_rng(0).uniform(-1.5, 1.5, size=(20, 14))
    q[:, 10] = -np.abs(q[:, 10]) - 0.1  # joint 4 has a negative range
    positions = feature.compute({"observation.state": q})
    model = mujoco.MjModel.from_xml_path(PANDA)
    data = mujoco.MjData(model)
    for i in range(len(q)):
        data.qpos[:7] = q[i, 7:]
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(positions[i], data.site("ee").xpos, rtol=0, atol=1e-6)


def test_fk_feature_from_urdf_matches_closed_form(tmp_path):
    urdf = tmp_path / "planar.urdf"
    limit = '<limit lower="-3" upper="3" effort="1" velocity="1"/>'
    urdf.write_text(f"""<robot name="planar">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>{limit}</joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.3 0 0"/><axis xyz="0 0 1"/>{limit}</joint>
  <joint name="flange" type="fixed"><parent link="l2"/><child link="tip"/>
    <origin xyz="0.2 0 0"/></joint>
</robot>""")
    feature = ForwardKinematicsFeature("tip", urdf, "observation.state[3:5]", "tip", FEATURES)
    q = np.random.default_rng(1).uniform(-2, 2, size=(30, 14))
    q1, q2 = q[:, 3], q[:, 4]
    out = feature.compute({"observation.state": q})
    np.testing.assert_allclose(
        out[:, 0], 0.3 * np.cos(q1) + 0.2 * np.cos(q1 + q2), rtol=0, atol=1e-7
    )
    np.testing.assert_allclose(
        out[:, 1], 0.3 * np.sin(q1) + 0.2 * np.sin(q1 + q2), rtol=0, atol=1e-7
    )
    np.testing.assert_allclose(out[:, 2], 0.1, rtol=0, atol=1e-7)  # pk parses in float32
    assert feature.to_dict() == {
        "model": str(urdf),
        "joints": "observation.state[3:5]",
        "end_link": "tip",
    }


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("l", "missing.xml", "observation.state[0:7]", "ee"), "missing.xml does not exist"),
        (("l", PANDA, "observation.state[0:6]", "ee"), "has 7 joints .* selects 6 columns"),
        (("l", PANDA, "observation.state[0:7]", "hand"), "no link, body or site 'hand'.*link7, ee"),
        (("bad.name", PANDA, "observation.state[0:7]", "ee"), "must be non-empty, without '.'"),
    ],
)
def test_fk_feature_errors(args, message):
    with pytest.raises(ValueError, match=message):
        ForwardKinematicsFeature(*args, FEATURES)
