"""proxemo-sim soak: a short clean run (the CI version of the long soak), injected faults, provenance reruns."""

import json

import mujoco
import numpy as np
import pytest

from proxemo_sim.cli import main
from proxemo_sim.envs.social_nav import SocialNavEnv
from proxemo_sim.provenance import provenance_path

REPORT_KEYS = {"steps", "resets", "nan", "warnings", "exceptions", "memory_growth", "memory", "steps_per_s",
               "wall_s", "exception_list", "warnings_by_kind", "failures", "passed", "provenance", "config"}
# Figures that a rerun of the same configuration must reproduce (memory and time may differ).
REPRODUCIBLE = ("steps", "resets", "nan", "warnings", "exceptions", "physics_faults", "successes", "collisions",
                "truncations", "reward_sum")


def _soak(tmp_path, *args, name="soak.json"):
    out = tmp_path / name
    code = main(["soak", "--json", str(out), *args])
    return code, json.loads(out.read_text())


def test_a_short_soak_with_ten_pedestrians_and_proxemo_is_clean(tmp_path):
    code, report = _soak(tmp_path, "--steps", "300", "--max-episode-steps", "100", "--num-pedestrians", "10")
    assert code == 0, report["failures"]
    assert REPORT_KEYS <= report.keys()
    assert report["steps"] == 300 and report["resets"] >= 3  # every 100 steps at the latest
    assert report["nan"] == 0 and report["warnings"] == 0 and report["exceptions"] == 0
    assert report["config"]["perception"] is True and report["config"]["classifier"] == "fast"
    memory = report["memory"]
    assert memory["baseline_step"] == 150 and 0 < memory["baseline_mb"] <= memory["peak_mb"]
    assert isinstance(report["memory_growth"], float) and abs(report["memory_growth"]) < 0.05
    assert report["steps_per_s"] > 0 and report["passed"] is True
    record = json.loads(provenance_path(tmp_path / "soak.json").read_text())
    assert record["command"] == "soak" and record["argv"][0] == "soak"
    assert record["seeds"] == {"reset": 0, "action_space": 0}
    assert record["config"]["warmup_steps"] == 150 and record["config"]["num_pedestrians"] == 10
    assert record["git_revision"] and record["packages"]["mujoco"] == mujoco.__version__


def test_the_provenance_record_runs_again_to_the_same_figures(tmp_path):
    first_code, first = _soak(tmp_path, "--steps", "200", "--max-episode-steps", "40", "--no-perception",
                              "--num-pedestrians", "4", "--seed", "3")
    record = json.loads(provenance_path(tmp_path / "soak.json").read_text())
    again = tmp_path / "again.json"
    argv = record["argv"]
    argv[argv.index("--json") + 1] = str(again)
    assert main(argv) == first_code == 0
    second = json.loads(again.read_text())
    assert {k: second[k] for k in REPRODUCIBLE} == {k: first[k] for k in REPRODUCIBLE}
    assert second["config"] == first["config"] and first["resets"] >= 5
    # ... and another seed gives other figures, so the comparison above has something to catch
    _, other = _soak(tmp_path, *argv[1:argv.index("--json")], "--seed", "4", name="other.json")
    assert other["reward_sum"] != first["reward_sum"]


def test_injected_faults_are_counted_and_the_run_goes_on(tmp_path, monkeypatch):
    original = SocialNavEnv.step
    calls = {"n": 0}

    def faulty_step(self, action):
        calls["n"] += 1
        if calls["n"] == 30:
            raise RuntimeError("injected fault")
        obs, reward, terminated, truncated, info = original(self, action)
        if calls["n"] == 60:
            reward = float("nan")
        if calls["n"] == 90:  # a warning kind the env itself ignores, so only the soak sees it
            self.world.data.warning.number[int(mujoco.mjtWarning.mjWARN_CONTACTFULL)] += 2
        return obs, reward, terminated, truncated, info

    monkeypatch.setattr(SocialNavEnv, "step", faulty_step)
    code, report = _soak(tmp_path, "--steps", "150", "--no-perception", "--num-pedestrians", "3")
    assert code == 1 and report["passed"] is False
    assert report["steps"] == 150  # the run went on after the exception
    assert report["exceptions"] == 1 and report["exception_resets"] == 1
    assert report["exception_list"] == [{"step": 30, "during": "step", "type": "RuntimeError",
                                         "message": "injected fault"}]
    assert report["nan"] == 1 and report["nan_list"] == [{"step": 60, "where": ["reward"]}]
    assert report["warnings"] == 2 and report["warnings_by_kind"] == {"mjWARN_CONTACTFULL": 2}
    assert any("exceptions" in f for f in report["failures"]) and any("nan" in f for f in report["failures"])


@pytest.mark.parametrize("args, message", [
    (["--steps", "0"], "--steps must be an integer >= 1"),
    (["--steps", "100", "--warmup-steps", "100"], "--warmup-steps (100) must be below --steps (100)"),
    (["--steps", "100", "--max-growth", "nan"], "--max-growth must be a fraction"),
    (["--steps", "100", "--env", "proxemo_sim/Nowhere-v1"], "--env: unknown environment"),
])
def test_bad_arguments_get_one_clear_line(tmp_path, capsys, args, message):
    assert main(["soak", "--json", str(tmp_path / "x.json"), *args]) == 2
    assert message in capsys.readouterr().err
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_nan_is_found_at_any_depth():
    from proxemo_sim.envs.soak import count_nan

    assert count_nan({"a": np.array([1.0, np.nan]), "b": {"c": [float("nan"), 2]}, "d": np.arange(3)}) == 2
    assert count_nan({"inf": np.inf, "text": "nan", "ints": np.zeros(4, np.int64)}) == 0
