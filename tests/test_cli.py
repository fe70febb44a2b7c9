"""The command line: demo and bench run and report; bad input gets one clear line."""

import json

import numpy as np
import pytest

from proxemo_sim.cli import main


def test_demo_prints_the_outcome(capsys, tmp_path):
    assert main(["demo", "--seed", "0", "--max-steps", "20", "--out", str(tmp_path / "d.rrd")]) == 0
    out = capsys.readouterr().out
    assert (tmp_path / "d.rrd").stat().st_size > 0
    assert "proxemo_sim/SocialNav-v6 seed 0" in out
    assert any(word in out for word in ("success", "collision", "timeout"))


def test_demo_tells_what_it_read_of_each_person_and_compares_with_another_policy(capsys, tmp_path):
    """AngryApproach: the one person's true emotion, ProxEmo's reading and the closest approach, and the same
    episode with plain dwa beside it."""
    assert main(["demo", "--env", "proxemo_sim/AngryApproach-v6", "--max-steps", "80", "--compare", "dwa",
                 "--out", str(tmp_path / "a.rrd")]) == 0
    out = capsys.readouterr().out
    assert "people: true emotion" in out and "#0 angry: first read at " in out and "comfort space" in out
    assert "the same episode (seed 0) with dwa" in out and "closest to a person (m)" in out
    assert "comfort_intrusion_rate_happy" not in out  # nobody happy in the scene: no n/a line
    assert main(["demo", "--compare", "teleport", "--out", str(tmp_path / "b.rrd")]) == 2
    assert "unknown policy 'teleport'" in capsys.readouterr().err and not (tmp_path / "b.rrd").exists()


def test_demo_rejects_unknown_env(capsys):
    assert main(["demo", "--env", "proxemo_sim/Nowhere-v9"]) == 2
    assert "unknown environment 'proxemo_sim/Nowhere-v9'" in capsys.readouterr().err


def test_bench_writes_json(tmp_path):
    out = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--steps", "20", "--pedestrians", "5", "10", "--no-vector", "--json",
                 str(out)]) == 0
    data = json.loads(out.read_text())
    for key in ("env_step_us", "physics_us", "lidar_us", "steps_per_s", "realtime_factor", "scenario",
                "pedestrians_us", "raw_us", "overhead_ratio", "full_steps_per_s"):
        assert key in data
    assert data["pedestrians"] == 10 and data["lidar_beams"] == 720
    assert data["physics_timestep"] == 0.01
    assert data["speedup_over_v0"] == pytest.approx(data["v0_env_step_us"] / data["env_step_us"])
    for n in (5, 10):
        lidar, full = data[f"crowd_{n}"]["lidar"], data[f"crowd_{n}"]["full"]
        assert lidar["overhead_ratio"] == pytest.approx(lidar["env_step_us"] / lidar["raw_us"])
        assert lidar["physics_substeps"] == 10 and lidar["timed_steps"] == 20
        # the stages and "other" make up the instrumented step
        for figures, stages in ((lidar, ("physics", "pedestrians", "lidar", "info", "other")),
                                (full, ("physics", "pedestrians", "lidar", "camera", "proxemo", "tracking",
                                        "costmap", "info", "other"))):
            assert sum(figures[f"share_{s}"] for s in stages) == pytest.approx(1.0)
            assert all(figures[f"{s}_us"] >= 0 for s in stages if s != "other")
    rounds = data["full_over_lidar_rounds"]
    assert data["full_over_lidar"] == pytest.approx(float(np.median(rounds["round_ratios"])), abs=1e-3)
    assert rounds["rounds"] == 2 == len(rounds["round_ratios"]) and rounds["full_step_us"] > 0
    assert not list(tmp_path.glob("*.tmp"))


def test_written_files_get_the_usual_permissions(tmp_path):
    import os
    import stat

    from proxemo_sim.files import atomic_write_text

    atomic_write_text(tmp_path / "out.json", "{}\n")
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE((tmp_path / "out.json").stat().st_mode) == 0o666 & ~umask


def _bad_invocations(tmp_path):
    """Per subcommand, arguments a user can get wrong; each must end in one line on stderr and exit 2."""
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder\n")
    garbage = tmp_path / "garbage.bvh"
    garbage.write_text("HIERARCHY\nnonsense\n")
    under = str(a_file / "x")
    return {
        "demo": [["--env", "proxemo_sim/Nowhere-v3"], ["--out", under + ".rrd"], ["--policy", "teleport"]],
        "bench": [["--json", str(tmp_path)], ["--steps", "-3"], ["--scenario", "no_such_room"]],
        "soak": [["--steps", "0"], ["--json", str(tmp_path)], ["--env", "proxemo_sim/Nowhere-v3"]],
        "eval": [["--policy", "teleport"], ["--episodes", "0"], ["--json", under + ".json"],
                 ["--env", "proxemo_sim/Nowhere-v3"]],
        "eval-perception": [["--classifier", "no_such_model"], ["--variants", "xray"], ["--episodes", "0"]],
        "harvest-windows": [["--out", str(tmp_path / "w.txt")], ["--out", under + ".npz"]],
        "report": [["--policies", "teleport", "--episodes", "1"], ["--out", under]],
        "gaits": [["make", "--per-emotion", "1", "--seed", "0", "--out", under],
                  ["make", "--per-emotion", "-1", "--seed", "0", "--out", str(tmp_path / "g")]],
        "train-proxemo": [["--data", str(tmp_path / "missing"), "--out", str(tmp_path / "m")],
                          ["--data", str(tmp_path), "--out", str(tmp_path / "m"), "--init-from", str(tmp_path / "x")],
                          ["--data", str(tmp_path), "--out", under],
                          ["--model", "lstm", "--data", str(tmp_path), "--out", str(tmp_path / "c"),
                           "--convention-augment", "nan"]],
        "eval-proxemo": [["--model", "no_such_model", "--data", str(tmp_path)]],
        "classify": [[str(tmp_path / "missing.bvh")], [str(garbage)], [str(a_file)]],
        "train-rl": [["--timesteps", "0", "--out", str(tmp_path / "r")], ["--out", under],
                     ["--env", "proxemo_sim/Nowhere-v3", "--out", str(tmp_path / "r2")],
                     ["--lidar-clip", "inf", "--out", str(tmp_path / "r3")],
                     ["--ent-coef", "nan", "--out", str(tmp_path / "r4")],
                     ["--resume", "--out", str(tmp_path / "r5")],
                     ["--algo", "sac", "--resume", "--out", str(tmp_path)]],
        "record": [["--out-dir", under], ["--policy", "teleport", "--out-dir", str(tmp_path / "rec")]],
    }


def test_no_user_error_ends_in_a_traceback(tmp_path, capsys):
    """Every subcommand, given arguments a user can get wrong, prints one line and exits 2 (issue 21)."""

    from proxemo_sim.cli import build_parser, main

    cases = _bad_invocations(tmp_path)
    commands = set(build_parser()._subparsers._group_actions[0].choices)
    assert commands == set(cases), f"cases missing for {sorted(commands - set(cases))}"
    for command, invocations in cases.items():
        for extra in invocations:
            argv = [command, *extra]
            try:
                code = main(argv)
            except SystemExit as exc:  # argparse's own errors
                code = exc.code
            err = capsys.readouterr().err.strip().splitlines()
            assert code == 2, (argv, code, err[-3:])
            assert err and "Traceback" not in "\n".join(err), (argv, err[-5:])
            assert err[-1].startswith(("proxemo-sim", "usage:")) or "error" in err[-1], (argv, err[-1])


def test_sigterm_ends_a_command_as_ctrl_c_does(tmp_path):
    """``kill PID`` (SIGTERM) on a long command: it ends as after Ctrl-C (one line, no traceback, the finished
    episodes kept in the journal, no half-written report), with exit code 143."""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "eval.json"
    proc = subprocess.Popen([sys.executable, "-m", "proxemo_sim.cli", "eval", "--policy", "greedy", "--episodes",
                             "100000", "--json", str(out)], stderr=subprocess.PIPE, text=True)
    journal = out.with_name(out.name + ".episodes.jsonl")
    try:
        deadline = time.monotonic() + 120
        while not (journal.exists() and journal.read_text().strip()) and time.monotonic() < deadline:
            time.sleep(0.5)  # until the first episode is in the journal
        assert proc.poll() is None, proc.stderr.read()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "Traceback" not in err and err.strip().splitlines()[-1] == "proxemo-sim eval: terminated"
    assert not out.exists() and journal.read_text().strip()
