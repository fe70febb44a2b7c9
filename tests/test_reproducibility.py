"""Results come out the same when a command runs again with the same configuration."""

import json

from proxemo_sim.cli import main


def test_eval_twice_gives_identical_figures(tmp_path):
    outs = [tmp_path / "first.json", tmp_path / "second.json"]
    for out in outs:
        assert main(["eval", "--policy", "greedy", "--episodes", "2", "--seed", "5", "--json", str(out),
                     "--no-progress"]) == 0
    first, second = (json.loads(p.read_text()) for p in outs)
    assert [e["seed"] for e in first["per_episode"]] == [5, 6]
    assert first == second
    # ... while other seeds give other episodes, so equality above is not a given
    other = tmp_path / "other.json"
    assert main(["eval", "--policy", "greedy", "--episodes", "2", "--seed", "7", "--json", str(other),
                 "--no-progress"]) == 0
    def metrics(report):
        return [{k: v for k, v in episode.items() if k != "seed"} for episode in report["per_episode"]]

    assert metrics(json.loads(other.read_text())) != metrics(first)
