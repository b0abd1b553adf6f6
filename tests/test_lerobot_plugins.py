"""The LeRobot plugins (``plugins/``) as LeRobot runs them.

A replayed leader arm (``it2pf_replay_leader``: episode 1 of the shipped ball dataset) drives the
real ``lerobot-record`` script, in a subprocess with no display, through the ``it2pf_assisted``
teleoperator (an exported GP-IT2PFL that maps the leader's joints to the follower's end-effector
position, a derived FK feature of the scene's MJCF, then position IK) on the ``it2pf_sim`` robot.
The recorded dataset is reloaded with ``LeRobotDataset`` and its actions are checked step by
step against the assistant run here on the same leader frames with the eager checkpoint.
"""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from torch_it2pf import load_model
from torch_it2pf.assist import SafetyConfig, StreamingPredictor
from torch_it2pf.assist.bimanual import BimanualAssist
from torch_it2pf.assist.data import load_columns
from torch_it2pf.export import export_model
from torch_it2pf.training import (
    DatasetConfig,
    ForwardKinematicsConfig,
    ModelConfig,
    SplitConfig,
    TrainConfig,
    train,
)

ROOT = Path(__file__).resolve().parents[1]
BALL = ROOT / "datasets" / "hand_foot_ball"
SCENE = str(ROOT / "torch_it2pf" / "sim" / "assets" / "hand_foot_ball.xml")
JOINTS = [f"joint{i}" for i in range(1, 8)]


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """GP-IT2PFL from the leader's joints to the follower's plate position (FK of its joints),
    fitted on episode 0; the checkpoint directory and its TorchScript export."""
    out = tmp_path_factory.mktemp("plugins")
    result = train(
        TrainConfig(
            dataset=DatasetConfig(str(BALL)),
            input=["observation.state[0:7]"],
            output=["follower_ee"],
            derived={
                "follower_ee": ForwardKinematicsConfig(SCENE, "observation.state[7:14]", "left_ee")
            },
            split=SplitConfig(train_episodes=[0], test_episodes=[1]),
            model=ModelConfig(
                "gp_it2pfl", {"n_rules": 3, "gp_observations": 48, "gp_iterations": 10}
            ),
            output_dir=str(out / "run"),
            plots=False,
            progress=False,
        ),
        log=lambda _: None,
    )
    export_model(load_model(result.checkpoint), out / "model.pt")
    return result.checkpoint, out / "model.pt"


def _start_joints() -> list[float]:
    from lerobot_robot_it2pf_sim import It2pfSim, It2pfSimConfig

    robot = It2pfSim(It2pfSimConfig(task="ball", seed=0))
    robot.connect()
    obs = robot.get_observation()
    robot.disconnect()
    return [obs[f"follower_{j}"] for j in JOINTS]


def test_lerobot_discovers_the_plugins():
    from lerobot.robots.config import RobotConfig
    from lerobot.teleoperators.config import TeleoperatorConfig
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()
    assert {"it2pf_assisted", "it2pf_replay_leader"} <= set(TeleoperatorConfig.get_known_choices())
    assert "it2pf_sim" in RobotConfig.get_known_choices()


def test_lerobot_record_with_assisted_teleoperator_on_sim_robot(checkpoint, tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ckpt, exported = checkpoint
    start = _start_joints()
    env = {
        k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL")
    }
    env.update(HF_LEROBOT_HOME=str(tmp_path / "home"), OMP_NUM_THREADS="1")
    record = Path(sys.executable).with_name("lerobot-record")
    cmd = [
        str(record),
        "--robot.type=it2pf_sim",
        "--robot.task=ball",
        "--robot.seed=0",
        "--robot.camera_names=[overview]",
        "--robot.camera_width=64",
        "--robot.camera_height=48",
        "--teleop.type=it2pf_assisted",
        f"--teleop.checkpoint={exported}",
        "--teleop.leader.type=it2pf_replay_leader",
        f"--teleop.leader.dataset={BALL}",
        "--teleop.leader.joints=observation.state[0:7]",
        "--teleop.leader.episode=1",
        "--teleop.leader.strip_prefix=leader_",
        "--teleop.leader_prefix=leader_",
        "--teleop.assisted_prefix=follower_",
        f"--teleop.start_joints={start}",
        "--dataset.repo_id=local/assisted",
        f"--dataset.root={tmp_path / 'rec'}",
        "--dataset.fps=100",
        "--dataset.episode_time_s=2",
        "--dataset.num_episodes=1",
        "--dataset.push_to_hub=false",
        "--dataset.video=false",
        "--dataset.single_task=squeeze the ball",
        "--play_sounds=false",
    ]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]

    ds = LeRobotDataset("local/assisted", root=tmp_path / "rec")
    names = ds.features["action"]["names"]
    assert names == [f"{r}_{j}" for r in ("leader", "follower") for j in JOINTS]
    assert ds.features["observation.images.overview"]["shape"] == (48, 64, 3)
    actions = np.stack([ds.hf_dataset[i]["action"].numpy() for i in range(ds.num_frames)])
    n = len(actions)
    assert ds.num_episodes == 1 and n >= 20, n  # 200 at full rate

    leader = load_columns(BALL, "observation.state[0:7]", [1])[0][:n]
    assist = BimanualAssist(
        StreamingPredictor(load_model(ckpt)),
        JOINTS,
        JOINTS,
        "leader_",
        "follower_",
        start,
        SafetyConfig(),
    )
    assist.reset()
    expected, predicted = [], []
    for row in leader:
        action = assist(dict(zip(JOINTS, row, strict=True)))
        expected.append([action[k] for k in names])
        predicted.append(assist.last.y)
    expected = np.asarray(expected)
    # the leader's joints as read, the assisted arm's from the model, step by step
    np.testing.assert_allclose(actions[:, :7], leader, rtol=0, atol=1e-6)
    np.testing.assert_allclose(actions[:, 7:], expected[:, 7:], rtol=0, atol=1e-5)
    assert np.abs(actions[:, 7:] - np.asarray(start)).max() > 1e-3  # the follower was driven
    # the stream's predictions are the model's causal predictions of these leader frames
    causal = load_model(ckpt).predict(leader, 0.01, causal=True).numpy()
    np.testing.assert_allclose(np.asarray(predicted), causal, rtol=0, atol=1e-9)


def test_assisted_teleoperator_names_what_the_robot_cannot_give(checkpoint):
    ckpt, _ = checkpoint
    predictor = StreamingPredictor(load_model(ckpt))
    with pytest.raises(ValueError, match="derived feature 'follower_ee'.*cannot be computed"):
        BimanualAssist(
            predictor, ["a", "b"], ["a", "b"], "left_", "right_", [0.0, 0.0], SafetyConfig()
        )
    with pytest.raises(ValueError, match="start_joints must be 7 finite values"):
        BimanualAssist(predictor, JOINTS, JOINTS, "leader_", "follower_", [0.0] * 6, SafetyConfig())


def test_the_teleoperator_loads_every_exported_format(checkpoint, tmp_path):
    from lerobot_teleoperator_it2pf import load_predictor

    from torch_it2pf.export.exported_program import export_program

    ckpt, scripted = checkpoint
    export_program(load_model(ckpt), tmp_path / "step.pt2")
    program, reference = load_predictor(tmp_path / "step.pt2"), load_predictor(scripted)
    assert (program.kind, reference.kind) == ("torch.export program", "TorchScript")
    x = np.stack([np.linspace(-0.2, 0.2, 7) + 0.01 * t for t in range(5)])
    program.reset()
    reference.reset()
    for row in x:
        got, expected = program.step(row), reference.step(row)
        np.testing.assert_allclose(got.y, expected.y, rtol=0, atol=1e-12)
        assert got.distance == pytest.approx(expected.distance, abs=1e-12)
        assert got.width == pytest.approx(expected.width, abs=1e-12)
    for a, b in zip(program.scores(x), reference.scores(x), strict=True):  # calibration's
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="not a file it2pf-export writes"):
        load_predictor(Path(__file__))


SO101 = (
    "shoulder_pan.pos",
    "shoulder_lift.pos",
    "elbow_flex.pos",
    "wrist_flex.pos",
    "wrist_roll.pos",
    "gripper.pos",
)


@pytest.fixture(scope="module")
def so101_checkpoint(tmp_path_factory):
    """A joint-space model on a bi_so_follower-shaped dataset (degrees): the right arm's six
    joints follow the left arm's, 0.2 s later, mirrored in pan and roll."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tmp_path_factory.mktemp("so101") / "demos"
    names = [f"{side}_{k}" for side in ("left", "right") for k in SO101]
    ds = LeRobotDataset.create(
        repo_id="test/so101",
        fps=30,
        features={
            "observation.state": {"dtype": "float32", "shape": (12,), "names": names},
            "action": {"dtype": "float32", "shape": (12,), "names": names},
        },
        root=root,
        robot_type="bi_so_follower",
        use_videos=False,
    )
    t = np.arange(300) / 30
    rng = np.random.default_rng(5)
    amplitude, phase = rng.uniform(10, 30, 6), rng.uniform(0, 2 * np.pi, 6)
    mirror = np.array([-1, 1, 1, 1, -1, 1])
    for scale in (1.0, 0.8):
        left = scale * amplitude * np.sin(2 * np.pi * t[:, None] / 3 + phase)
        right = mirror * scale * amplitude * np.sin(2 * np.pi * (t[:, None] - 0.2) / 3 + phase)
        for row in np.hstack([left, right]).astype(np.float32):
            ds.add_frame({"observation.state": row, "action": row, "task": "mirror"})
        ds.save_episode()
    ds.finalize()
    result = train(
        TrainConfig(
            dataset=DatasetConfig(str(root)),
            input=["action[0:6]"],
            output=["action[6:12]"],
            split=SplitConfig(train_episodes=[0], test_episodes=[1]),
            model=ModelConfig("linear_tsk", {"n_rules": 3}),
            output_dir=str(root.parent / "run"),
            plots=False,
            progress=False,
        ),
        log=lambda _: None,
    )
    return result.checkpoint, load_columns(root, "action[0:6]", [1])[0]


def test_joint_space_model_commands_the_assisted_arm_directly(so101_checkpoint):
    ckpt, leader = so101_checkpoint
    model = load_model(ckpt)
    assist = BimanualAssist(
        StreamingPredictor(model), SO101, SO101, "left_", "right_", [0.0] * 6, None, dt=1 / 30
    )
    assist.reset()
    actions = [assist(dict(zip(SO101, row, strict=True))) for row in leader]
    right = np.array([[a[f"right_{k}"] for k in SO101] for a in actions])
    np.testing.assert_allclose(
        right, model.predict(leader, 1 / 30, causal=True).numpy(), rtol=0, atol=1e-9
    )
    assert [actions[-1][f"left_{k}"] for k in SO101] == leader[-1].tolist()
    # with the safety layer, a lost leader joint holds the arm: it decelerates, never speeds up
    safe = BimanualAssist(
        StreamingPredictor(model),
        SO101,
        SO101,
        "left_",
        "right_",
        right[0],
        SafetyConfig(max_angular_speed=180, max_angular_accel=3000),
        dt=1 / 30,
    )
    safe.reset()
    for row in leader[:9]:
        safe(dict(zip(SO101, row, strict=True)))
    earlier = safe.command
    safe(dict(zip(SO101, leader[9], strict=True)))
    before = safe.command
    reading = dict(zip(SO101[1:], leader[10, 1:], strict=True))  # shoulder_pan missing
    after = safe(reading)
    assert safe.safety.active[0] == "nonfinite_hold"
    assert after["left_shoulder_pan.pos"] == leader[9, 0]  # the last reading is repeated
    assert (np.abs(safe.command - before) <= np.abs(before - earlier) + 1e-12).all()
    with pytest.raises(ValueError, match="fitted at dt = 0.0333.*loop runs at 0.01"):
        BimanualAssist(
            StreamingPredictor(model), SO101, SO101, "left_", "right_", [0.0] * 6, None, dt=0.01
        )


def test_failed_leader_reads_hold_then_raise(checkpoint):
    from lerobot_teleoperator_it2pf import (
        It2pfAssisted,
        It2pfAssistedConfig,
        It2pfReplayLeaderConfig,
    )

    ckpt, _ = checkpoint
    leader = It2pfReplayLeaderConfig(
        dataset=str(BALL), joints="observation.state[0:7]", episode=1, strip_prefix="leader_"
    )
    teleop = It2pfAssisted(
        It2pfAssistedConfig(
            leader=leader,
            checkpoint=str(ckpt),
            start_joints=_start_joints(),
            leader_prefix="leader_",
            assisted_prefix="follower_",
            max_missed_reads=3,
        )
    )
    teleop.connect()
    read = teleop.leader.get_action

    def broken():
        raise ConnectionError("no status packet")

    teleop.leader.get_action = broken
    with pytest.raises(ConnectionError):  # no reading yet that could be repeated
        teleop.get_action()
    teleop.leader.get_action = read
    for _ in range(5):
        last = teleop.get_action()
    teleop.leader.get_action = broken
    held, active = [], []
    for _ in range(2):
        held.append(teleop.get_action())
        active.append(teleop.assist.safety.active)
    assert [a[0] for a in active] == ["nonfinite_hold"] * 2
    assert [h[f"leader_{j}"] for h in held for j in JOINTS] == 2 * [
        last[f"leader_{j}"] for j in JOINTS
    ]
    with pytest.raises(ConnectionError, match="no status packet"):
        teleop.get_action()
    teleop.leader.get_action = read
    assert teleop.get_action().keys() == last.keys()  # reads again after a recovery
    teleop.disconnect()
    assert not teleop.is_connected
