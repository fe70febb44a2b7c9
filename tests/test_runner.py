"""The evaluation harness: seeded episodes, same figures every time, clear errors."""

import pytest

from proxemo_sim.eval.runner import evaluate, load_policy, run_episode


def test_episodes_are_reproducible_and_aggregated():
    a = evaluate("greedy", "proxemo_sim/Plaza-v0", episodes=2, seed=3, progress=False)
    b = evaluate("greedy", "proxemo_sim/Plaza-v0", episodes=2, seed=3, progress=False)
    assert a["per_episode"] == b["per_episode"]
    assert a["episodes"] == 2 and [e["seed"] for e in a["per_episode"]] == [3, 4]
    assert 0.0 <= a["success_rate"]["mean"] <= 1.0
    single = run_episode("greedy", "proxemo_sim/Plaza-v0", 4)
    assert single["path_length"] == a["per_episode"][1]["path_length"]


def test_bad_names_are_refused():
    with pytest.raises(ValueError, match="unknown policy 'astar'"):
        load_policy("astar")
    with pytest.raises(ValueError, match="unknown environment"):
        evaluate("greedy", "proxemo_sim/Nowhere-v0", episodes=1)
    with pytest.raises(ValueError, match="episodes must be a positive integer"):
        evaluate("greedy", "proxemo_sim/Plaza-v0", episodes=0)
