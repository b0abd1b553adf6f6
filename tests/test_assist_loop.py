"""End to end: a small model drives the follower in MuJoCo for a few hundred steps."""

import math

import numpy as np
import pytest

from torch_it2pf.assist import (
    INTERVENTIONS,
    Assistant,
    AssistEpisode,
    EpisodeMetrics,
    SafetyConfig,
    SignalMap,
    StreamingPredictor,
    calibrate,
    completion_time,
    run_episode,
    summarise,
)
from torch_it2pf.registry import make_model
from torch_it2pf.sim import CONTROL_DT, make_env, make_operator, record_episode

STEPS = 120
SEED = 0  # the recording's seed: the leader replays the training episode, in distribution
LEADER = ["leader_x", "leader_y", "leader_z"]
FOLLOWER = ["follower_x", "follower_y", "follower_z"]


@pytest.fixture(scope="module")
def recorded():
    env = make_env("ball", 0)
    return record_episode(env, make_operator(env, 0), max_frames=STEPS)


@pytest.fixture(scope="module")
def model(recorded):
    m = make_model("gp_it2pfl", n_rules=3, gp_observations=48, gp_iterations=5)
    m.fit(recorded.leader_target, recorded.follower_target, CONTROL_DT)
    y = recorded.follower_target
    m.metadata = {
        "input_features": ["action"],
        "input_names": LEADER,
        "output_features": ["action"],
        "output_names": FOLLOWER,
        "workspace": {"low": y.min(0).tolist(), "high": y.max(0).tolist()},
    }
    return m


def _run(model, recorded, safety=True):
    env = make_env("ball", SEED)
    predictor = StreamingPredictor(model)
    calibration = calibrate(predictor, [recorded.leader_target]) if safety else None
    assistant = Assistant.build(predictor, env, SafetyConfig() if safety else None, calibration)
    return run_episode(env, make_operator(env, SEED), assistant, max_steps=STEPS), assistant


@pytest.fixture(scope="module")
def assisted(model, recorded):
    return _run(model, recorded)


def test_assisted_episode_streams_the_model_in_the_loop(model, assisted):
    episode, assistant = assisted
    assert len(episode) == STEPS and episode.assisted
    assert episode.follower_command.shape == (STEPS, 3)
    assert episode.interventions.shape == (STEPS, len(INTERVENTIONS))
    # The loop's commands are the model's causal predictions from the leader commands it saw,
    # wherever the safety layer left them alone.
    offline = model.predict(episode.leader_target, CONTROL_DT, causal=True).numpy()
    free = ~episode.interventions.any(axis=1)
    assert free.mean() > 0.8
    np.testing.assert_allclose(episode.follower_command[free], offline[free], rtol=0, atol=1e-9)
    assert np.isfinite(episode.distance).all() and np.isfinite(episode.width).all()
    counts = dict(zip(INTERVENTIONS, episode.interventions.sum(0).tolist(), strict=True))
    assert assistant.safety.counts == counts
    assert counts["ood_hold"] == counts["uncertainty_hold"] == 0


def test_reference_and_assisted_share_the_operator_leader(recorded, assisted):
    episode = assisted[0]
    env = make_env("ball", SEED)
    reference = run_episode(env, make_operator(env, SEED), max_steps=STEPS)
    np.testing.assert_array_equal(reference.follower_command, reference.follower_reference)
    np.testing.assert_array_equal(reference.follower_command, recorded.follower_target[:STEPS])
    # the first seconds of the ball script are timed: the leader does not depend on the follower
    np.testing.assert_array_equal(episode.leader_target, reference.leader_target)
    metrics = EpisodeMetrics.of(reference)
    assert metrics.position_rmse == 0.0 and metrics.hold_fraction == 0.0
    scored = EpisodeMetrics.of(episode)
    err = episode.follower_command - episode.follower_reference
    np.testing.assert_allclose(
        [scored.rmse[c] for c in "xyz"], np.sqrt((err**2).mean(0)), rtol=1e-12
    )
    assert scored.duration == pytest.approx(STEPS * CONTROL_DT)


def test_without_safety_commands_the_raw_prediction(model, recorded):
    episode, assistant = _run(model, recorded, safety=False)
    assert assistant.safety is None and not episode.interventions.any()
    offline = model.predict(episode.leader_target, CONTROL_DT, causal=True).numpy()
    np.testing.assert_allclose(episode.follower_command, offline, rtol=0, atol=1e-9)


def test_completion_time_is_the_start_of_the_final_success_run():
    dt = 0.01
    assert completion_time(np.array([0, 0, 1, 1], bool), dt) == pytest.approx(0.03)
    assert completion_time(np.array([1, 0, 1], bool), dt) == pytest.approx(0.03)
    assert completion_time(np.array([1, 1], bool), dt) == pytest.approx(0.01)
    assert math.isnan(completion_time(np.array([1, 0], bool), dt))
    with pytest.raises(ValueError, match="1-D"):
        completion_time(np.zeros((2, 2), bool), dt)


def test_summarise_aggregates_episodes():
    def episode(success, offset):
        n = 4
        ref = np.zeros((n, 3))
        return AssistEpisode(
            task="ball",
            assisted=True,
            leader_target=np.zeros((n, 3)),
            follower_command=ref + offset,
            follower_reference=ref,
            success=np.array(success, bool),
            distance=np.zeros(n),
            width=np.zeros(n),
            interventions=np.eye(n, len(INTERVENTIONS), dtype=bool),
            contact=np.array([[True, True]] * n),
            object_pos=np.array([[0, 0, 0.0], [0, 0, 0.05], [0, 0, 0.05], [1, 2, 0.0]]),
            object_z0=0.0,
            follower_names=("x", "y", "z"),
            predicted_index=(0, 1, 2),
        )

    runs = [
        EpisodeMetrics.of(episode([0, 0, 1, 1], 0.002)),
        EpisodeMetrics.of(episode([0, 0, 0, 0], 0.004)),
    ]
    s = summarise(runs)
    assert s["successes"] == 1 and s["success_rate"] == 0.5
    assert s["success_per_episode"] == [True, False]
    assert s["success_interval"][0] < 0.5 < s["success_interval"][1]
    assert s["completion_time_mean"] == pytest.approx(0.03) and s["completion_time_std"] == 0
    assert s["position_rmse"] == pytest.approx(0.003)
    assert s["interventions"]["nonfinite_hold"] == 1.0 and s["hold_fraction"] == 0.75
    assert s["follower_lift_rate"] == 1.0 and runs[0].object_end == [1.0, 2.0, 0.0]
    with pytest.raises(ValueError, match="at least one"):
        summarise([])


def test_signal_map_from_metadata_for_the_tools():
    names = {
        "leader": ("x", "y", "z", "roll", "theta"),
        "follower": ("x", "y", "z", "roll", "theta"),
    }
    meta = {
        "input_features": ["action"],
        "input_names": ["leader_x", "leader_y", "leader_z", "leader_theta"],
        "output_features": "action",
        "output_names": ["follower_x", "follower_y", "follower_z", "follower_theta"],
    }
    sig = SignalMap.from_metadata(meta, names, 4, 4)
    assert sig.input_source == "leader_target" and sig.input_index == (0, 1, 2, 4)
    leader = np.array([1.0, 2, 3, 4, 5])
    np.testing.assert_array_equal(sig.model_input(leader, {}), [1, 2, 3, 5])
    target = sig.compose(np.array([7.0, 8, 9, 0.5]), np.array([0.0, 0, 0, 0.25, 0]))
    np.testing.assert_array_equal(target, [7, 8, 9, 0.25, 0.5])  # roll keeps its default
    pose = {
        **meta,
        "input_features": ["observation.leader_ee"],
        "input_names": ["x", "y", "z", "theta"],
    }
    sig = SignalMap.from_metadata(pose, names, 4, 4)
    obs = {"leader_pose": np.array([9.0, 8, 7, 6, 5])}
    np.testing.assert_array_equal(sig.model_input(leader, obs), [9, 8, 7, 5])


@pytest.mark.parametrize(
    "change, match",
    [
        ({"input_names": None}, "lacks"),
        ({"input_features": ["action", "observation.leader_ee"]}, "must be one key"),
        ({"input_names": ["leader_x", "leader_y", "leader_q"]}, "no element named"),
        ({"output_names": ["follower_x", "follower_y"]}, "2 names"),
        ({"output_names": ["follower_x", "follower_x", "follower_y"]}, "twice"),
    ],
)
def test_signal_map_errors_name_the_problem(change, match):
    meta = {
        "input_features": ["action"],
        "input_names": LEADER,
        "output_features": ["action"],
        "output_names": FOLLOWER,
        **change,
    }
    names = {"leader": ("x", "y", "z"), "follower": ("x", "y", "z")}
    with pytest.raises(ValueError, match=match):
        SignalMap.from_metadata(meta, names, 3, 3)


def test_build_checks_the_rate_and_the_workspace(model, recorded):
    env = make_env("ball", SEED)
    predictor = StreamingPredictor(model)
    assistant = Assistant.build(predictor, env, SafetyConfig(workspace_margin=0.0))
    y = recorded.follower_target
    np.testing.assert_allclose(
        assistant.safety.lower, np.maximum(y.min(0), env.workspace["follower"][0])
    )
    np.testing.assert_allclose(
        assistant.safety.upper, np.minimum(y.max(0), env.workspace["follower"][1])
    )
    assert math.isinf(assistant.safety.max_distance)  # no calibration: holds off
    predictor.dt = 0.02
    with pytest.raises(ValueError, match="dt = 0.02"):
        Assistant.build(predictor, env)


@pytest.mark.parametrize("successes, episodes", [(0, 20), (19, 20), (20, 20), (38, 40), (5, 10)])
def test_success_interval_is_the_set_of_rates_the_score_test_keeps(successes, episodes):
    from torch_it2pf.assist.metrics import Z_95, success_interval

    # brute force: the rates p on a fine grid with |k - n p| <= z sqrt(n p (1 - p))
    p = np.linspace(0.0, 1.0, 2_000_001)
    kept = p[np.abs(successes - episodes * p) <= Z_95 * np.sqrt(episodes * p * (1 - p))]
    low, high = success_interval(successes, episodes)
    assert low == pytest.approx(kept.min(), abs=1e-6)
    assert high == pytest.approx(kept.max(), abs=1e-6)
    with pytest.raises(ValueError, match="successes <= episodes"):
        success_interval(episodes + 1, episodes)


def test_paired_success_p_is_the_exact_two_sided_binomial_of_the_discordant_seeds():
    from math import comb

    from torch_it2pf.assist.metrics import paired_success_p

    def by_enumeration(only_a: int, only_b: int) -> float:
        # P(a split of the n discordant seeds at least as far from n / 2 as the one seen)
        n = only_a + only_b
        far = abs(only_a - n / 2)
        return sum(comb(n, j) for j in range(n + 1) if abs(j - n / 2) >= far) / 2**n

    for only_a, only_b, both in [(1, 0, 19), (10, 0, 5), (7, 2, 11), (3, 3, 0), (0, 0, 20)]:
        a = [True] * (only_a + both) + [False] * only_b
        b = [False] * only_a + [True] * (both + only_b)
        assert paired_success_p(a, b) == pytest.approx(by_enumeration(only_a, only_b), rel=1e-12)
    assert paired_success_p([True] * 10, [False] * 10) == pytest.approx(2 / 1024)
    with pytest.raises(ValueError, match="same seeds"):
        paired_success_p([True], [True, False])
