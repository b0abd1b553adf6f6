"""pytorch-kinematics chains vs MuJoCo, a NumPy Panda DH transcription and finite differences."""

import mujoco
import numpy as np
import pytest

from torch_it2pf.sim.kinematics import LimbKinematics
from torch_it2pf.sim.scene import limb_mjcf, limbs_for, load_model

# Published Franka Emika Panda modified DH table: (a_{i-1}, d_i, alpha_{i-1}).
PANDA_DH = [
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -np.pi / 2),
    (0.0, 0.316, np.pi / 2),
    (0.0825, 0.0, np.pi / 2),
    (-0.0825, 0.384, -np.pi / 2),
    (0.0, 0.0, np.pi / 2),
    (0.088, 0.0, np.pi / 2),
]
PANDA_LIMITS = np.array(
    [
        [-2.8973, 2.8973],
        [-1.7628, 1.7628],
        [-2.8973, 2.8973],
        [-3.0718, -0.0698],
        [-2.8973, 2.8973],
        [-0.0175, 3.7525],
        [-2.8973, 2.8973],
    ]
)
FLANGE, PLATE_FACE = 0.107, 0.010


def _limbs():
    cases = []
    for task in ("ball", "peg_transfer"):
        model = load_model(task)
        for spec in limbs_for(task):
            cases.append(pytest.param((model, spec), id=f"{task}-{spec.role}-{spec.prefix}"))
    return cases


@pytest.fixture(scope="module", params=_limbs())
def limb(request):
    model, spec = request.param
    return model, spec, LimbKinematics(limb_mjcf(model, spec), spec.ee_site)


def _random_q(kin, rng, n):
    return rng.uniform(kin.lower, kin.upper, size=(n, kin.dof))


def test_fk_matches_mujoco_site(limb):
    model, spec, kin = limb
    data = mujoco.MjData(model)
    adr = [model.joint(n).qposadr[0] for n in kin.joint_names]
    qs = _random_q(kin, np.random.default_rng(0), 50)
    pos, rot = kin.forward(qs)
    for q, p, r in zip(qs, pos, rot, strict=True):
        data.qpos[adr] = q
        mujoco.mj_kinematics(model, data)
        site = data.site(spec.ee_site)
        # pk parses MJCF offsets in float32: agreement is ~3e-8 m, far inside 1e-6.
        np.testing.assert_allclose(p, site.xpos, atol=1e-6, rtol=0)
        np.testing.assert_allclose(r, site.xmat.reshape(3, 3), atol=1e-6, rtol=0)


def test_jacobian_matches_finite_differences_and_mujoco(limb):
    model, spec, kin = limb
    data = mujoco.MjData(model)
    adr = [model.joint(n).qposadr[0] for n in kin.joint_names]
    dofs = [model.joint(n).dofadr[0] for n in kin.joint_names]
    rng = np.random.default_rng(1)
    for q in _random_q(kin, rng, 5):
        jac, _, _ = kin.jacobian(q)
        h, fd = 1e-6, np.zeros((3, kin.dof))
        for j in range(kin.dof):
            dq = np.zeros(kin.dof)
            dq[j] = h
            fd[:, j] = (kin.forward(q + dq)[0] - kin.forward(q - dq)[0]) / (2 * h)
        np.testing.assert_allclose(jac[:3], fd, atol=1e-6)
        data.qpos[adr] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        jp, jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, data, jp, jr, model.site(spec.ee_site).id)
        np.testing.assert_allclose(jac[:3], jp[:, dofs], atol=1e-6)
        np.testing.assert_allclose(jac[3:], jr[:, dofs], atol=1e-6)


def _dh_fk(q, base_pos, base_quat):
    def rot_x(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])

    def rot_z(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])

    def trans(x, y, z):
        t = np.eye(4)
        t[:3, 3] = x, y, z
        return t

    base = np.eye(4)
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, base_quat)
    base[:3, :3], base[:3, 3] = mat.reshape(3, 3), base_pos
    t = base
    for (a, d, alpha), theta in zip(PANDA_DH, q, strict=True):
        t = t @ rot_x(alpha) @ trans(a, 0, 0) @ rot_z(theta) @ trans(0, 0, d)
    return t @ trans(0, 0, FLANGE + PLATE_FACE)


def test_panda_matches_published_dh_table_and_limits():
    model = load_model("block")
    rng = np.random.default_rng(2)
    for spec in limbs_for("block"):
        kin = LimbKinematics(limb_mjcf(model, spec), spec.ee_site)
        np.testing.assert_allclose(np.stack([kin.lower, kin.upper], 1), PANDA_LIMITS, atol=1e-6)
        body = model.body(spec.prefix + "link0")
        for q in _random_q(kin, rng, 20):
            t = _dh_fk(q, body.pos, body.quat)
            pos, rot = kin.forward(q)
            np.testing.assert_allclose(pos, t[:3, 3], atol=1e-6)
            np.testing.assert_allclose(rot, t[:3, :3], atol=1e-6)


def test_jacobian_cache_returns_fresh_copies(limb):
    _, _, kin = limb
    q = np.random.default_rng(4).uniform(kin.lower, kin.upper)
    first = kin.jacobian(q)
    for a in first:
        a[...] = np.nan  # the caller may scribble on its result
    second = kin.jacobian(q)
    fresh = LimbKinematics.jacobian(kin, q[None])  # batched: never cached
    for a, b in zip(second, fresh, strict=True):
        np.testing.assert_array_equal(a, b[0])


def test_kinematics_rejects_bad_input():
    model = load_model("peg_transfer")
    spec = limbs_for("peg_transfer")[0]
    kin = LimbKinematics(limb_mjcf(model, spec), spec.ee_site)
    with pytest.raises(ValueError, match="shape"):
        kin.forward(np.zeros(kin.dof + 1))
    with pytest.raises(ValueError, match="NaN"):
        kin.jacobian(np.full(kin.dof, np.nan))
    pos, rot = kin.forward(np.zeros((2, 3, kin.dof)))
    assert pos.shape == (2, 3, 3) and rot.shape == (2, 3, 3, 3)


def test_unknown_task_lists_valid_names():
    with pytest.raises(ValueError, match="ball, block, conveyor, peg_transfer"):
        limbs_for("juggling")
