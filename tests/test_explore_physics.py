"""ScoutExplore-v0 in full physics with the shipped learned policy: short episodes under make_vec."""
import dataclasses

import gymnasium as gym
import numpy as np

import scout_env  # noqa: F401
from scout_env.agents import FrontierAgent
from scout_env.envs.explore import ExploreConfig
from scout_env.exploration import ExplorationConfig
from scout_env.terrain import TerrainConfig

# a 6 m RoI on a 20 m DEM and a 30 s budget: a few high-level steps per episode
SHORT = ExploreConfig(roi=6.0, step_time_limit_s=15.0,
                      exploration=ExplorationConfig(time_budget_s=30.0))


def test_two_envs_under_make_vec_explore_with_the_learned_policy():
    envs = gym.make_vec("scout_env/ScoutExplore-v0", num_envs=2, vectorization_mode="sync",
                        config=SHORT, terrain_config=TerrainConfig(size=20.0), terrain_seed=4)
    obs, info = envs.reset(seed=[0, 1])
    assert obs["map"].shape == (2, 3, 64, 64)
    agent = FrontierAgent()
    coverage0 = info["coverage_pct"].copy()
    assert np.all(coverage0 > 0)  # the approach already mapped part of the RoI
    done = np.zeros(2, bool)
    best = coverage0.copy()  # the most either env covered before its first episode ended
    for _ in range(6):
        actions = [agent(None, {k: info[k][i] for k in ("action_mask", "candidate_score")})
                   if info["action_mask"][i].any() else 0 for i in range(2)]
        obs, r, term, trunc, info = envs.step(np.array(actions))
        assert np.all(np.isfinite(r))
        best = np.where(done, best, np.maximum(best, info["coverage_pct"]))
        done |= term | trunc
        if done.all():
            break
    # every env explored: its first episode's coverage grew (a scout that fell at once would not)
    assert np.all(best > coverage0 + 1.0), (coverage0, best)
    envs.close()
