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


def test_an_eval_record_holds_the_arguments_that_run_it_again(tmp_path):
    from proxemo_sim.cli import build_parser
    from proxemo_sim.envs.registration import DEFAULT_ENV
    from proxemo_sim.provenance import provenance_path, write_command_provenance

    parser = build_parser()
    args = parser.parse_args(["eval", "--policy", "greedy", "--episodes", "3", "--seed", "4", "--no-progress",
                              "--json", str(tmp_path / "eval.json")])
    path = write_command_provenance(args.json, args, seeds=[4, 5, 6])
    assert path == provenance_path(tmp_path / "eval.json")
    record = json.loads(path.read_text())
    assert record["command"] == "eval" and record["seeds"] == [4, 5, 6]
    assert record["config"]["episodes"] == 3 and record["config"]["env"] == DEFAULT_ENV
    assert record["git_revision"] and record["packages"]["gymnasium"]
    again = parser.parse_args(record["argv"])
    assert {k: v for k, v in vars(again).items() if k != "func"} == {k: v for k, v in vars(args).items() if k != "func"}


def test_eval_writes_a_record_whose_arguments_give_the_same_figures(tmp_path):
    from proxemo_sim.provenance import provenance_path

    out = tmp_path / "eval.json"
    assert main(["eval", "--policy", "greedy", "--episodes", "2", "--seed", "3", "--json", str(out),
                 "--no-progress"]) == 0
    record = json.loads(provenance_path(out).read_text())
    assert record["seeds"] == [3, 4] and record["git_revision"] and record["packages"]["mujoco"]
    argv = list(record["argv"])
    again = tmp_path / "again.json"
    argv[argv.index("--json") + 1] = str(again)
    assert main(argv) == 0
    assert json.loads(again.read_text()) == json.loads(out.read_text())
