"""Robot descriptions as pip packages ship them: gym-aloha's bimanual ViperX MJCF (``<include>``
files, STL meshes, a free-floating box), gymnasium's Pusher arm, and a URDF with ``package://``
and relative mesh paths.

Forward kinematics is checked against MuJoCo's own body and site positions of the same file, and
against a closed form for the URDF.
"""

import json
from pathlib import Path

import gym_aloha
import gymnasium
import mujoco
import numpy as np
import pytest
import torch

from torch_it2pf.cli.train import main as train_main
from torch_it2pf.data.derived import ForwardKinematicsFeature
from torch_it2pf.sim.descriptions import load_serial_chain

ALOHA = Path(gym_aloha.__file__).parent / "assets" / "bimanual_viperx_transfer_cube.xml"
ARM = ("waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate")
NAMES = [f"{side}_{j}" for side in ("left", "right") for j in (*ARM, "gripper")]
FEATURES = {"observation.state": {"shape": (14,), "names": NAMES}}
LIMITS = np.array([[-3.1, 3.1], [-1.8, 1.2], [-1.7, 1.6], [-3.1, 3.1], [-1.8, 2.2], [-3.1, 3.1]])


def _mujoco_positions(states: np.ndarray, frame: str, site: bool = False) -> np.ndarray:
    """MuJoCo's world position ``(N, 3)`` of ``frame`` with the left arm at ``states[:, 0:6]``."""
    model = mujoco.MjModel.from_xml_path(str(ALOHA))
    data = mujoco.MjData(model)
    adr = [model.joint(f"vx300s_left/{j}").qposadr[0] for j in ARM]
    out = []
    for q in states:
        data.qpos[adr] = q[:6]
        mujoco.mj_kinematics(model, data)
        out.append((data.site(frame) if site else data.body(frame)).xpos.copy())
    return np.asarray(out)


def test_aloha_left_gripper_fk_matches_mujoco():
    states = np.random.default_rng(0).uniform(LIMITS[:, 0], LIMITS[:, 1], size=(40, 6))
    states = np.hstack([states, np.zeros((40, 8))])
    feature = ForwardKinematicsFeature(
        "left_ee", ALOHA, "observation.state[0:6]", "vx300s_left/gripper_link", FEATURES
    )
    assert feature.chain.get_joint_parameter_names() == [f"vx300s_left/{j}" for j in ARM]
    out = feature.compute({"observation.state": states})
    np.testing.assert_allclose(
        out, _mujoco_positions(states, "vx300s_left/gripper_link"), rtol=0, atol=1e-6
    )
    # a site as the end frame, the joints named instead of sliced
    site = ForwardKinematicsFeature(
        "focus",
        ALOHA,
        "observation.state[" + ",".join(f"left_{j}" for j in ARM) + "]",
        "left_cam_focus",
        FEATURES,
    )
    np.testing.assert_allclose(
        site.compute({"observation.state": states}),
        _mujoco_positions(states, "left_cam_focus", site=True),
        rtol=0,
        atol=1e-6,
    )


@pytest.mark.parametrize(
    ("path", "end"),
    [
        (ALOHA, "vx300s_right/gripper_link"),
        # gymnasium's Pusher: a 7-joint arm beside bodies with two slide joints each
        (Path(gymnasium.__file__).parent / "envs" / "mujoco" / "assets" / "pusher.xml", "tips_arm"),
    ],
)
def test_fk_matches_mujoco_on_shipped_mjcf(path, end):
    chain = load_serial_chain(path, end)
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    names = chain.get_joint_parameter_names()
    low, high = (np.asarray(b) for b in chain.get_joint_limits())
    q = np.random.default_rng(2).uniform(low, high, size=(25, len(names)))
    fk = chain.forward_kinematics(torch.tensor(q)).get_matrix()[:, :3, 3].numpy()
    for i, row in enumerate(q):
        data.qpos[[model.joint(n).qposadr[0] for n in names]] = row
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(fk[i], data.body(end).xpos, rtol=0, atol=1e-6)


def test_unknown_end_frame_lists_candidates_and_free_joint_is_refused():
    with pytest.raises(
        ValueError,
        match="no link, body or site 'gripper'.*vx300s_left/gripper_link.*left_cam_focus",
    ):
        load_serial_chain(ALOHA, "gripper")
    with pytest.raises(ValueError, match="joint 'red_box_joint' of body 'box'.*FREE"):
        load_serial_chain(ALOHA, "box")


def test_urdf_with_package_and_relative_mesh_paths(tmp_path):
    urdf = tmp_path / "arm" / "urdf" / "arm.urdf"
    urdf.parent.mkdir(parents=True)
    limit = '<limit lower="-3" upper="3" effort="1" velocity="1"/>'
    urdf.write_text(f"""<?xml version="1.0"?>
<robot name="arm">
  <link name="base"><visual><geometry>
    <mesh filename="package://arm_description/meshes/base.stl"/></geometry></visual></link>
  <link name="upper"><visual><geometry><mesh filename="../meshes/upper.dae" scale="1 1 1"/>
    </geometry></visual></link>
  <link name="tool"/>
  <joint name="lift" type="revolute"><parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="0 1 0"/>{limit}</joint>
  <joint name="flange" type="fixed"><parent link="upper"/><child link="tool"/>
    <origin xyz="0 0 0.4"/></joint>
  <transmission name="t"><type>transmission_interface/SimpleTransmission</type>
    <joint name="lift"><hardwareInterface>PositionJointInterface</hardwareInterface></joint>
    <actuator name="m"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <gazebo reference="upper"><material>Gazebo/Grey</material></gazebo>
</robot>""")
    chain = load_serial_chain(urdf, "tool")
    q = np.linspace(-1.5, 1.5, 7)
    pos = chain.forward_kinematics(torch.tensor(q[:, None])).get_matrix()[:, :3, 3].numpy()
    np.testing.assert_allclose(
        pos, np.stack([0.4 * np.sin(q), 0 * q, 0.2 + 0.4 * np.cos(q)], 1), rtol=0, atol=1e-6
    )
    with pytest.raises(ValueError, match="no link, body or site 'flange'.*base, upper, tool"):
        load_serial_chain(urdf, "flange")


@pytest.fixture(scope="module")
def aloha_dataset(tmp_path_factory):
    """Three 12 s episodes at 50 fps of ALOHA joint states: the left arm follows the right arm's
    periodic motion 0.1 s later, mirrored (waist and rolls negated), at three amplitudes."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = tmp_path_factory.mktemp("aloha") / "bimanual_viperx"
    rng = np.random.default_rng(3)
    centre = np.array([0.0, -0.6, 0.8, 0.0, -0.2, 0.0])
    mirror = np.array([-1.0, 1.0, 1.0, -1.0, 1.0, -1.0])
    ds = LeRobotDataset.create(
        repo_id="test/aloha",
        fps=50,
        features={
            "observation.state": {"dtype": "float32", "shape": (14,), "names": NAMES},
            "action": {"dtype": "float32", "shape": (14,), "names": NAMES},
        },
        root=root,
        robot_type="aloha",
        use_videos=False,
    )
    t = np.arange(600) / 50
    states = []
    amplitude, phase = rng.uniform(0.1, 0.35, 6), rng.uniform(0, 2 * np.pi, 6)
    for scale in (0.8, 1.0, 0.9):  # the held-out episode's range lies inside the others'
        angle = 2 * np.pi * t[:, None] / 4.0 + phase
        right = centre + scale * amplitude * np.sin(angle)
        lag = 2 * np.pi * 0.1 / 4.0  # 0.1 s
        left = mirror * (centre + scale * amplitude * np.sin(angle - lag))
        state = np.zeros((len(t), 14))
        state[:, 0:6], state[:, 7:13], state[:, [6, 13]] = left, right, 0.03
        for row in state.astype(np.float32):
            ds.add_frame({"observation.state": row, "action": row, "task": "mirror"})
        ds.save_episode()
        states.append(state.astype(np.float32).astype(np.float64))
    ds.finalize()
    return root, states


def test_it2pf_train_learns_left_gripper_position_on_aloha_mjcf(aloha_dataset, tmp_path):
    root, states = aloha_dataset
    out = tmp_path / "run"
    status = train_main(
        [
            "--dataset.root",
            str(root),
            "--derived.left_ee.model",
            str(ALOHA),
            "--derived.left_ee.joints",
            "observation.state[0:6]",
            "--derived.left_ee.end_link",
            "vx300s_left/gripper_link",
            "--input",
            "observation.state[7:13]",
            "--output",
            "left_ee",
            "--split.test_episodes",
            "[2]",
            "--model.name",
            "gp_it2pfl",
            "--model.n_rules",
            "3",
            "--model.gp_observations",
            "48",
            "--model.gp_iterations",
            "10",
            "--output_dir",
            str(out),
            "--plots",
            "false",
            "--progress",
            "false",
        ]
    )
    assert status == 0
    metrics = json.loads((out / "metrics.json").read_text())
    truth = _mujoco_positions(states[2], "vx300s_left/gripper_link")
    # learnt to well under the spread of the held-out gripper positions
    assert metrics["test"]["mean_axis_rmse"] < 0.1 * truth.std(axis=0).mean()
    config = json.loads((out / "train_config.json").read_text())
    assert config["derived"]["left_ee"]["end_link"] == "vx300s_left/gripper_link"


def test_train_help_documents_every_derived_option(capsys):
    with pytest.raises(SystemExit):
        train_main(["--help"])
    text = capsys.readouterr().out
    for option, words in (
        ("model", "str, default '': MJCF"),
        ("joints", "str, default ''"),
        ("end_link", "str, default 'ee': link, body or site"),
    ):
        line = next(x for x in text.splitlines() if f"--derived.NAME.{option} " in x)
        assert words in line, line
