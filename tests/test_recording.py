"""LeRobot recording: frames, determinism, offline loading, the shipped datasets, the CLI."""

from pathlib import Path

import numpy as np
import pytest

from torch_it2pf.cli.record import main as record_main
from torch_it2pf.data.recording import dataset_features, make_frame
from torch_it2pf.sim import make_env
from torch_it2pf.sim.handles import JawKeys, handle_target, heading

DATASETS = Path(__file__).resolve().parents[1] / "datasets"
SHIPPED = {
    "hand_foot_ball": "ball",
    "hand_foot_block": "block",
    "hand_foot_conveyor": "conveyor",
    "peg_transfer": "peg_transfer",
    "peg_transfer_16": "peg_transfer",
}


def _load(root, repo_id):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(repo_id, root=root)


def _columns(ds):
    return ds.hf_dataset.with_format("numpy")[:]


def test_make_frame_types_and_validation():
    env = make_env("peg_transfer", 0)
    obs = env.reset()
    frame = make_frame(obs, obs["leader_pose"], obs["follower_pose"], False, "task text")
    features = dataset_features(env)
    for key, ft in features.items():
        assert frame[key].shape == tuple(ft["shape"]) and len(ft["names"]) == ft["shape"][0]
        assert frame[key].dtype == (np.bool_ if key == "next.success" else np.float32)
    assert features["action"]["names"][:5] == [
        f"leader_{n}" for n in ("x", "y", "z", "roll", "theta")
    ]
    bad = dict(obs, joint_pos=np.full_like(obs["joint_pos"], np.inf))
    with pytest.raises(ValueError, match="observation.state contains NaN or inf"):
        make_frame(bad, obs["leader_pose"], obs["follower_pose"], False, "task text")


def test_recording_is_deterministic_and_loads_offline(tmp_path, capsys):
    roots = [tmp_path / "a", tmp_path / "b", tmp_path / "c"]
    for root, seed in zip(roots, (4, 4, 5), strict=True):
        assert (
            record_main(
                [
                    "--task",
                    "block",
                    "--episodes",
                    "2",
                    "--seed",
                    str(seed),
                    "--root",
                    str(root),
                    "--max-frames",
                    "30",
                ]
            )
            == 0
        )
    assert "2 episodes, 60 frames, success 0/2" in capsys.readouterr().out
    a, b, c = (_load(r, "torch-it2pf/block") for r in roots)
    assert a.fps == 100 and a.num_episodes == 2 and a.num_frames == 60
    np.testing.assert_array_equal(a.meta.episodes["dataset_from_index"], [0, 30])
    np.testing.assert_array_equal(a.meta.episodes["dataset_to_index"], [30, 60])
    cols_a, cols_b, cols_c = _columns(a), _columns(b), _columns(c)
    for key in cols_a:
        np.testing.assert_array_equal(cols_a[key], cols_b[key])  # same seed: identical data
    assert not np.array_equal(cols_a["action"], cols_c["action"])  # another seed differs
    assert (roots[0] / "README.md").read_text().count("| 0 | 30 | False |") == 1


def test_cli_rejects_bad_arguments(tmp_path):
    with pytest.raises(SystemExit):
        record_main(["--task", "juggling", "--root", str(tmp_path / "x")])
    with pytest.raises(SystemExit):
        record_main(["--task", "ball", "--episodes", "0", "--root", str(tmp_path / "x")])
    with pytest.raises(SystemExit):
        record_main(["--task", "ball", "--root", str(tmp_path)])  # exists already
    with pytest.raises(SystemExit):
        record_main(["--task", "ball", "--episodes", "5", "--evaluate", "3", "--no-save"])


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_shipped_dataset(name):
    root = DATASETS / name
    ds = _load(root, f"torch-it2pf/{name}")
    env = make_env(SHIPPED[name], 0)
    assert ds.fps == 100 and ds.num_episodes >= 5
    for key, ft in dataset_features(env).items():
        assert ds.features[key]["names"] == ft["names"]
        assert tuple(ds.features[key]["shape"]) == tuple(ft["shape"])
    start = np.asarray(ds.meta.episodes["dataset_from_index"])
    stop = np.asarray(ds.meta.episodes["dataset_to_index"])
    assert start[0] == 0 and stop[-1] == ds.num_frames and np.all(start[1:] == stop[:-1])
    assert np.all(stop - start >= 1000)
    cols = _columns(ds)
    success = cols["next.success"].reshape(-1)
    assert success[stop - 1].all() and not success[start].any()  # every episode succeeded
    assert np.all(np.diff(cols["episode_index"]) >= 0)
    # recorded end-effector poses are pytorch-kinematics FK of the recorded joints
    rows = np.random.default_rng(0).choice(ds.num_frames, 200, replace=False)
    state = cols["observation.state"][rows].astype(np.float64)
    n_lead = len(env.leader.state_names)
    for limb, key, offset in (
        (env.leader, "observation.leader_ee", 0),
        (env.follower, "observation.follower_ee", n_lead),
    ):
        pos, _ = limb.kin.forward(state[:, offset : offset + limb.kin.dof])
        np.testing.assert_allclose(cols[key][rows, :3], pos, atol=1e-5)
    dim = env.leader.target_dim
    for role, part in (("leader", cols["action"][:, :dim]), ("follower", cols["action"][:, dim:])):
        low, high = env.workspace[role]
        assert np.all(part >= low - 1e-6) and np.all(part <= high + 1e-6)
    assert (root / "README.md").is_file()


def test_shipped_datasets_fit_in_20_mb():
    size = sum(f.stat().st_size for f in DATASETS.rglob("*") if f.is_file())
    assert size <= 20 * 2**20


def test_interactive_handles_to_targets():
    assert heading(np.array([np.cos(0.3), 0, 0, np.sin(0.3)])) == pytest.approx(0.6)
    keys = JawKeys()
    keys.on_key(327)  # keypad 7: open the leader's jaws one step
    keys.on_key(326)  # keypad 6: close the follower's
    assert keys.theta == {"leader": pytest.approx(0.4), "follower": pytest.approx(0.2)}
    for _ in range(50):
        keys.on_key(327)
    assert keys.theta["leader"] == keys.high and not keys.finished
    keys.on_key(335)
    assert keys.finished
    env = make_env("peg_transfer", 0)
    env.reset()
    mocap = int(env.model.body("follower_handle").mocapid[0])
    env.data.mocap_pos[mocap] = [0.51, -0.05, 0.07]
    env.data.mocap_quat[mocap] = [np.cos(0.1), 0, 0, np.sin(0.1)]
    np.testing.assert_allclose(handle_target(env, "follower", keys), [0.51, -0.05, 0.07, 0.2, 0.2])
    arm = make_env("ball", 0)
    arm.reset()
    np.testing.assert_allclose(
        handle_target(arm, "leader", keys),
        arm.data.mocap_pos[int(arm.model.body("leader_handle").mocapid[0])],
    )
    with pytest.raises(ValueError, match="role"):
        handle_target(arm, "third", keys)


class _FakeViewer:
    """Stands in for ``mujoco.viewer.launch_passive``: drags the leader handle, then finishes."""

    def __init__(self, model, data, key_callback):
        import mujoco

        self.data, self.key_callback, self.syncs = data, key_callback, 0
        self.perturb = mujoco.MjvPerturb()  # nothing selected: the pose perturbation is a no-op
        self.mocap = int(model.body("leader_handle").mocapid[0])

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def is_running(self):
        return True

    def lock(self):
        import contextlib

        return contextlib.nullcontext()

    def sync(self):
        self.syncs += 1
        self.data.mocap_pos[self.mocap, 0] += 0.001  # the person drags the handle along +x
        if self.syncs == 25:
            self.key_callback(335)  # keypad Enter: episode finished


def test_interactive_recording_loop_without_a_display(tmp_path, monkeypatch):
    import mujoco.viewer

    monkeypatch.setattr(
        mujoco.viewer,
        "launch_passive",
        lambda model, data, key_callback: _FakeViewer(model, data, key_callback),
    )
    root = tmp_path / "interactive"
    assert (
        record_main(["--task", "ball", "--episodes", "1", "--root", str(root), "--interactive"])
        == 0
    )
    cols = _columns(_load(root, "torch-it2pf/ball"))
    lead_x = cols["action"][:, 0]
    assert lead_x.shape == (25,)
    np.testing.assert_allclose(np.diff(lead_x), 0.001, atol=1e-6)  # each frame follows the drag
    follower = cols["action"][:, 3:]  # its handle was left alone
    np.testing.assert_allclose(follower, np.broadcast_to(follower[0], follower.shape), atol=1e-7)
    assert "interactive operator" in (root / "README.md").read_text()
