"""Every script in examples/ runs its --smoke mode (a few seconds each)."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def load_example(name: str, monkeypatch):
    """Import examples/<name>.py as a module (its folder on sys.path, as when run as a script)."""
    monkeypatch.syspath_prepend(str(EXAMPLES))
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, module)  # dataclasses look their module up while defining
    spec.loader.exec_module(module)
    return module


def test_every_example_has_a_smoke_test():
    scripts = sorted(p.stem for p in EXAMPLES.glob("*.py") if not p.stem.startswith("_"))
    assert scripts == ["classify_bvh", "compare_planners", "record_episode", "train_ppo"]


def test_train_ppo_smoke(tmp_path, monkeypatch, capsys):
    import torch

    threads = torch.get_num_threads()
    module = load_example("train_ppo", monkeypatch)
    args = module.parse(module.Args, ["--smoke", "--out", str(tmp_path / "ppo")])
    try:
        report = module.main(args)
    finally:
        torch.set_num_threads(threads)
    assert args.total_timesteps == 256 and report["episodes"] == 1
    assert sorted(p.name for p in (tmp_path / "ppo").iterdir()) == ["args.json", "eval.json", "policy.safetensors"]
    from safetensors.torch import load_file

    weights = load_file(tmp_path / "ppo" / "policy.safetensors")
    assert any("action_net" in k for k in weights)
    assert "PPO on proxemo_sim/SocialNav-v6: 256 steps" in capsys.readouterr().out


def test_compare_planners_smoke(tmp_path, monkeypatch, capsys):
    module = load_example("compare_planners", monkeypatch)
    out = tmp_path / "compare.json"
    results = module.main(module.parse(module.Args, ["--smoke", "--out", str(out)]))
    assert set(results) == {"greedy", "dwa-proxemo"}
    assert all(r["episodes"] == 1 for r in results.values())
    text = capsys.readouterr().out
    assert "greedy" in text and "dwa-proxemo" in text and out.is_file()


def test_classify_bvh_smoke(monkeypatch, capsys):
    module = load_example("classify_bvh", monkeypatch)
    result = module.main(module.parse(module.Args, ["--smoke"]))
    assert result["emotion"] in ("happy", "sad", "angry", "neutral")
    assert abs(sum(result["emotion_probs"].values()) - 1.0) < 1e-4 and len(result["windows"]) >= 1
    assert "generated_sad.bvh:" in capsys.readouterr().out


def test_classify_bvh_needs_a_path(monkeypatch):
    module = load_example("classify_bvh", monkeypatch)
    with pytest.raises(SystemExit, match="--path"):
        module.main(module.parse(module.Args, []))


def test_record_episode_smoke_as_a_script(tmp_path):
    """Run as a script, with rerun's own --save option (rr.script_add_args / rr.script_setup)."""
    out = tmp_path / "smoke.rrd"
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    proc = subprocess.run([sys.executable, str(EXAMPLES / "record_episode.py"), "--smoke", "--policy", "greedy",
                           "--save", str(out)], capture_output=True, text=True, timeout=120, env=env, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert f"recording: {out}" in proc.stdout
    frames = [c for c in RrdReader(out).stream() if str(c.entity_path) == "/world/robot/camera" and not c.is_static]
    assert sum(c.num_rows for c in frames) == 11  # reset and 10 steps, one RGB frame each
