"""The built-in world, the observation schedule (the dtsum pitfall) and truth runs."""

import numpy as np
import pytest

from camsensor.core.slam.world import WorldConfig, simulate_world, true_controls


def test_observation_every_8_steps_exactly():
    cfg = WorldConfig(n_steps=1000)
    assert cfg.observe_every_steps == 8
    run = simulate_world(cfg, np.random.default_rng(0))
    assert run.obs_step[0] == 7                   # after the 8th control step (0-based 7)
    assert set(np.diff(run.obs_step)) == {8}      # never 9
    assert len(run.obs_step) == 1000 // 8


def test_observe_period_must_be_whole_multiple():
    with pytest.raises(ValueError, match="whole multiple"):
        _ = WorldConfig(dt_observe_s=0.21).observe_every_steps


def test_one_lap_length_matches_simulator():
    # oracle: SLAM.md, "one lap of it takes about 8,779 control steps"
    n = len(true_controls(WorldConfig(n_steps=None, n_loops=1)))
    assert abs(n - 8779) <= 2


def test_truth_is_deterministic_and_noise_is_seeded():
    cfg = WorldConfig(n_steps=200)
    a = simulate_world(cfg, np.random.default_rng(5))
    b = simulate_world(cfg, np.random.default_rng(5))
    c = simulate_world(cfg, np.random.default_rng(6))
    np.testing.assert_array_equal(a.odometry, b.odometry)
    np.testing.assert_array_equal(a.true_pose, c.true_pose)       # truth uses the noise-free controls
    assert not np.array_equal(a.odometry, c.odometry)


def test_noise_has_configured_sd():
    # oracle: the configured sd; 8225 draws give a relative sd error ~ 1/sqrt(2 * 8225) = 0.8%, 5% is > 6 sigma
    cfg = WorldConfig()
    run = simulate_world(cfg, np.random.default_rng(1))
    controls = true_controls(cfg)
    sd = (run.odometry - controls).std(axis=0)
    np.testing.assert_allclose(sd, [cfg.sigma_speed_mps, cfg.sigma_steer_rad], rtol=0.05)


def test_landmark_stride_thins_the_map():
    assert len(WorldConfig(landmark_stride=2).landmarks()) == 18
    with pytest.raises(ValueError):
        WorldConfig(landmark_stride=0).landmarks()
