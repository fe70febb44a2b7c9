"""``--engine ray``: the same seeds give the same figures as the local engine, on a small local Ray."""

import json
import sys

import pytest

from proxemo_sim.eval.runner import RAY_MISSING, MissingExtraError, evaluate

ENV = "proxemo_sim/Crossing-v1"
SHORT = {"max_episode_steps": 30}  # short episodes: the comparison, not the navigation, is under test


@pytest.fixture
def small_ray(monkeypatch):
    """A 2-CPU local Ray started by the test, so the engine must use it and leave it running."""
    ray = pytest.importorskip("ray")
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="warning")
    yield ray
    ray.shutdown()


@pytest.mark.slow
def test_ray_gives_the_local_figures_and_keeps_a_ray_it_did_not_start(small_ray):
    local = evaluate("dwa", ENV, episodes=3, seed=5, env_kwargs=SHORT, progress=False)
    on_ray = evaluate("dwa", ENV, episodes=3, seed=5, engine="ray", env_kwargs=SHORT, progress=False)
    assert [e["seed"] for e in on_ray["per_episode"]] == [5, 6, 7]
    assert on_ray["per_episode"] == local["per_episode"]
    assert on_ray["engine"] == "ray"
    assert {k: v for k, v in on_ray.items() if k != "engine"} == {k: v for k, v in local.items() if k != "engine"}
    # The episodes differ from one another, so equal lists mean each seed landed in its own place.
    assert len({e["path_length"] for e in local["per_episode"]}) == 3
    assert small_ray.is_initialized()


@pytest.mark.slow
def test_eval_command_on_ray_starts_and_stops_its_own_ray(tmp_path, monkeypatch, capsys):
    ray = pytest.importorskip("ray")
    from proxemo_sim.cli import main

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    assert not ray.is_initialized()
    out = tmp_path / "eval.json"
    assert main(["eval", "--policy", "greedy", "--env", ENV, "--episodes", "2", "--seed", "3", "--engine", "ray",
                 "--workers", "2", "--json", str(out), "--no-progress"]) == 0
    assert not ray.is_initialized()
    data = json.loads(out.read_text())
    local = evaluate("greedy", ENV, episodes=2, seed=3, progress=False)
    assert data["engine"] == "ray"
    assert data["per_episode"] == json.loads(json.dumps(local["per_episode"]))
    assert data["success_rate"] == json.loads(json.dumps(local["success_rate"]))
    assert "success_rate" in capsys.readouterr().out


def test_missing_ray_is_one_clear_error(monkeypatch, capsys):
    from proxemo_sim.cli import main

    monkeypatch.setitem(sys.modules, "ray", None)  # makes `import ray` fail as if it were not installed
    with pytest.raises(MissingExtraError, match=r"pip install 'proxemo-sim\[ray\]'"):
        evaluate("greedy", ENV, episodes=1, engine="ray", progress=False)
    assert main(["eval", "--policy", "greedy", "--env", ENV, "--episodes", "1", "--engine", "ray"]) == 2
    assert RAY_MISSING in capsys.readouterr().err


def test_bad_engine_workers_and_policy_are_refused_before_any_ray_starts():
    with pytest.raises(ValueError, match="unknown engine 'dask'"):
        evaluate("greedy", ENV, episodes=1, engine="dask")
    with pytest.raises(ValueError, match="workers must be a positive integer"):
        evaluate("greedy", ENV, episodes=1, engine="ray", workers=0)
    with pytest.raises(ValueError, match="unknown policy 'astar'"):
        evaluate("astar", ENV, episodes=1, engine="ray")
