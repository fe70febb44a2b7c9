"""proxemo-sim report: every policy on every scenario, a table, plots, a record; resumable."""

import json

import pytest

from proxemo_sim.cli import main


def test_report_writes_table_plots_and_record_and_resumes(tmp_path, monkeypatch):
    out = tmp_path / "results"
    argv = ["report", "--policies", "greedy", "dwa", "--envs", "proxemo_sim/AngryApproach-v1",
            "proxemo_sim/Plaza-v1", "--episodes", "2", "--seed", "3", "--out", str(out), "--no-progress"]
    assert main(argv) == 0
    text = (out / "README.md").read_text()
    assert "## proxemo_sim/AngryApproach-v1" in text and "## proxemo_sim/Plaza-v1" in text
    assert text.count("| greedy |") == 4 and text.count("| dwa |") == 4  # the main table and the by-emotion one
    for name in ("success_rate.png", "min_clearance.png", "comfort_intrusion_rate.png", "tradeoff.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    # intrusions split by the true emotion of the person, for the emotions each crowd has (AngryApproach: angry)
    angry = text.split("## proxemo_sim/AngryApproach-v1")[1].split("## ")[0]
    assert "| policy | angry |" in angry and "| greedy | " in angry.split("| policy | angry |")[1]
    results = json.loads((out / "results.json").read_text())
    assert results["proxemo_sim/Plaza-v1"]["dwa"]["episodes"] == 2
    record = json.loads((out / "README.md.provenance.json").read_text())
    assert record["command"] == "report" and record["seeds"] == [3, 4]
    assert len(list((out / "runs").glob("*.json"))) == 4

    # dwa-fixed's radius is looked up before anything runs: a scene without a measured one fails at once
    assert main(["report", "--policies", "dwa-fixed", "--envs", "proxemo_sim/Plaza-v1", "--episodes", "1",
                 "--out", str(tmp_path / "other"), "--no-progress"]) == 2
    assert not (tmp_path / "other").exists()

    # A folder holding a report is not run over without being asked
    assert main(argv) == 2
    assert main([*argv, "--resume", "--overwrite"]) == 2

    # An interrupted pair keeps its finished episodes: a journalled episode is not run again.
    import proxemo_sim.eval.runner as runner

    pair = out / "runs" / "Plaza-v1__dwa.json"
    journal = pair.with_name(pair.name + ".episodes.jsonl")
    calls = []
    real_episode = runner.run_episode

    def counting(spec, env_id, seed, *args, **kwargs):
        calls.append(seed)
        if len(calls) == 2:
            raise KeyboardInterrupt  # Ctrl-C during the pair's second episode
        return real_episode(spec, env_id, seed, *args, **kwargs)

    pair.unlink()
    monkeypatch.setattr(runner, "run_episode", counting)
    assert main([*argv, "--resume"]) == 130
    assert journal.is_file() and len(journal.read_text().splitlines()) == 1
    calls.clear()
    monkeypatch.setattr(runner, "run_episode", lambda spec, e, seed, *a, **k: (calls.append(seed), real_episode(
        spec, e, seed, *a, **k))[1])
    assert main([*argv, "--resume"]) == 0
    assert calls == [4] and not journal.exists()
    resumed = json.loads((out / "results.json").read_text())
    strip = lambda summary: {k: v for k, v in summary.items() if k != "wall_s"}  # noqa: E731
    assert strip(resumed["proxemo_sim/Plaza-v1"]["dwa"]) == strip(results["proxemo_sim/Plaza-v1"]["dwa"])
    results = resumed

    # --resume reuses every finished pair: no episode runs again

    monkeypatch.setattr(runner, "evaluate", lambda *a, **k: pytest.fail("evaluated again"))
    assert main([*argv, "--resume"]) == 0
    assert json.loads((out / "results.json").read_text()) == results


def test_report_refuses_a_missing_agent_folder(tmp_path, capsys):
    assert main(["report", "--policies", "dwa", str(tmp_path / "no_agent"), "--episodes", "1",
                 "--out", str(tmp_path / "r")]) == 2
    assert "neither a scripted policy" in capsys.readouterr().err
