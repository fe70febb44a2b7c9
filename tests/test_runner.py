"""The evaluation harness: seeded episodes, same figures every time, clear errors."""

import pytest

from proxemo_sim.eval.runner import evaluate, load_policy, run_episode


def test_episodes_are_reproducible_and_aggregated():
    a = evaluate("greedy", "proxemo_sim/Plaza-v1", episodes=2, seed=3, progress=False)
    b = evaluate("greedy", "proxemo_sim/Plaza-v1", episodes=2, seed=3, progress=False)
    assert a["per_episode"] == b["per_episode"]
    assert a["episodes"] == 2 and [e["seed"] for e in a["per_episode"]] == [3, 4]
    assert 0.0 <= a["success_rate"]["mean"] <= 1.0
    single = run_episode("greedy", "proxemo_sim/Plaza-v1", 4)
    assert single["path_length"] == a["per_episode"][1]["path_length"]


def test_bad_names_are_refused():
    with pytest.raises(ValueError, match="unknown policy 'astar'"):
        load_policy("astar")
    with pytest.raises(ValueError, match="unknown environment"):
        evaluate("greedy", "proxemo_sim/Nowhere-v1", episodes=1)
    with pytest.raises(ValueError, match="episodes must be a positive integer"):
        evaluate("greedy", "proxemo_sim/Plaza-v1", episodes=0)


def test_eval_command_writes_the_json_keys(tmp_path, capsys):
    import json

    from proxemo_sim.cli import main

    out = tmp_path / "eval.json"
    assert main(["eval", "--policy", "greedy", "--env", "proxemo_sim/Crossing-v1", "--episodes", "2",
                 "--json", str(out), "--no-progress"]) == 0
    data = json.loads(out.read_text())
    for key in ("success_rate", "collision_rate", "timeout_rate", "nav_time", "path_length", "min_clearance",
                "danger_rate", "personal_space_compliance", "comfort_intrusion_rate", "episodes"):
        assert key in data
    assert "success_rate" in capsys.readouterr().out


@pytest.mark.parametrize("name, env_id", [("ppo_socialnav", "proxemo_sim/SocialNav-v0"),
                                           ("ppo_socialnav_v1", "proxemo_sim/SocialNav-v1"),
                                           ("ppo_mixed_v3", "proxemo_sim/Crossing-v3"),
                                           ("ppo_mixed_v4", "proxemo_sim/Crossing-v4")])
def test_a_shipped_agent_is_found_by_name_and_navigates(name, env_id):
    from proxemo_sim.eval.runner import agent_folder, load_policy

    folder = agent_folder(name)
    assert folder is not None and (folder / "policy.safetensors").is_file()
    assert agent_folder(f"../{name}") is None and agent_folder("no_such_agent") is None
    policy, env_kwargs = load_policy(name)
    assert policy.action_map == "forward" and env_kwargs == {}
    result = run_episode(name, env_id, seed=0)
    assert result["success"] == 1.0  # seed 0 is one of its successes on its own version (eval JSONs beside it)


def test_the_shielded_agent_is_found_by_name_and_keeps_its_shield():
    from proxemo_sim.eval.runner import load_policy

    policy, env_kwargs = load_policy("ppo_mixed_shield")
    assert policy.action_map == "shielded" and env_kwargs == {}
    result = run_episode("ppo_mixed_shield", "proxemo_sim/Doorway-v6", seed=0)
    assert result["success"] == 1.0  # measured once (its card's figures are seeds 20000-20049)


def test_the_history_agent_is_found_by_name_and_keeps_its_scans_and_shield():
    from proxemo_sim.eval.runner import load_policy

    policy, env_kwargs = load_policy("ppo_mixed_history")
    assert policy.action_map == "shielded" and env_kwargs == {}
    assert (policy.history.frames, policy.history.stride) == (3, 2)
    # a Crossing episode that ppo_mixed_shield, with the current scan only, times out on (both cards' seeds)
    assert run_episode("ppo_mixed_history", "proxemo_sim/Crossing-v6", seed=20003)["success"] == 1.0


def test_the_cautious_agent_is_found_by_name_and_keeps_its_motion_history_and_map():
    from proxemo_sim.eval.runner import load_policy

    policy, env_kwargs = load_policy("ppo_mixed_cautious")
    assert policy.action_map == "cautious_shielded" and env_kwargs == {}
    assert (policy.history.frames, policy.history.stride, policy.history.motion) == (3, 2, True)
    # a Corridor episode that ppo_mixed_history ends in a robot-caused collision (seeds of both cards)
    assert run_episode("ppo_mixed_cautious", "proxemo_sim/Corridor-v6", seed=20003)["success"] == 1.0
    assert run_episode("ppo_mixed_history", "proxemo_sim/Corridor-v6", seed=20003)["collision_robot"] == 1.0


def test_an_agent_folder_cannot_set_the_task_it_is_scored_on():
    from proxemo_sim.eval.runner import observation_kwargs

    with pytest.warns(UserWarning, match="goal_tolerance"):
        kept = observation_kwargs({"observations": ("lidar", "goal"), "goal_tolerance": 1e9, "goal_reward": 1e6,
                                   "classifier": "fast"})
    assert kept == {"observations": ("lidar", "goal"), "classifier": "fast"}


def test_an_interrupted_eval_keeps_its_episodes_and_resumes_to_the_same_figures(tmp_path, monkeypatch):
    import json

    import pytest

    from proxemo_sim.eval import runner

    env, journal = "proxemo_sim/SocialNav-v3", tmp_path / "eval.json.episodes.jsonl"
    clean = runner.evaluate("greedy", env, 3, seed=40, progress=False)
    real, calls = runner.run_episode, []

    def flaky(*args, **kwargs):
        calls.append(args[2])
        if len(calls) == 3:
            raise KeyboardInterrupt  # Ctrl-C during the third episode
        return real(*args, **kwargs)

    monkeypatch.setattr(runner, "run_episode", flaky)
    with pytest.raises(KeyboardInterrupt):
        runner.evaluate("greedy", env, 3, seed=40, progress=False, journal=journal)
    assert len(journal.read_text().splitlines()) == 2  # two finished episodes kept
    # A line cut short by a crash while writing it is dropped, and the next line does not join it.
    with open(journal, "a") as f:
        f.write('{"policy": "greedy", "env": "proxemo_sim/SocialNav-v3", "resu')
    monkeypatch.setattr(runner, "run_episode", real)
    again = runner.evaluate("greedy", env, 3, seed=40, progress=False, journal=journal, resume=True)
    assert [json.loads(line)["result"]["seed"] for line in journal.read_text().splitlines()] == [40, 41, 42]
    assert json.dumps(again["per_episode"]) == json.dumps(clean["per_episode"])
    assert again["success_rate"] == clean["success_rate"]
    with pytest.raises(ValueError, match="another run"):
        runner.evaluate("dwa", env, 3, seed=40, progress=False, journal=journal, resume=True)
