"""A full disk, simulated by a file-size limit (RLIMIT_FSIZE, with SIGXFSZ ignored, so a write past it fails
with EFBIG as one past a full disk fails with ENOSPC): every writing command ends with one line and exit 2, and
leaves no partial folder behind and earlier results intact."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

resource = pytest.importorskip("resource")  # POSIX only
import signal  # noqa: E402

PROXEMO_SIM = str(Path(sys.executable).parent / "proxemo-sim")


def _run_limited(args: list[str], limit_bytes: int) -> subprocess.CompletedProcess:
    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))

    return subprocess.run([PROXEMO_SIM, *args], preexec_fn=limit, capture_output=True, text=True, timeout=300)


def _one_line_error(run: subprocess.CompletedProcess, command: str) -> str:
    assert run.returncode == 2, run.stderr[-1500:]
    assert "Traceback" not in run.stderr
    last = run.stderr.strip().splitlines()[-1]
    assert last.startswith(f"proxemo-sim {command}: error: could not write"), last
    return last


def test_writing_commands_fail_cleanly_on_a_full_disk(tmp_path):
    data = tmp_path / "data"
    assert subprocess.run([PROXEMO_SIM, "gaits", "make", "--per-emotion", "3", "--seed", "1", "--out", str(data)],
                          capture_output=True, timeout=300).returncode == 0
    before = (data / "features.h5").read_bytes()

    # gaits make: a new folder is not left half-written; an existing dataset survives --overwrite failing.
    run = _run_limited(["gaits", "make", "--per-emotion", "20", "--seed", "2", "--out", str(tmp_path / "g")], 100_000)
    _one_line_error(run, "gaits")
    run = _run_limited(["gaits", "make", "--per-emotion", "20", "--seed", "2", "--out", str(data), "--overwrite"],
                       100_000)
    _one_line_error(run, "gaits")
    assert (data / "features.h5").read_bytes() == before

    # train-proxemo and train-rl: no run folder is left without its first checkpoint.
    run = _run_limited(["train-proxemo", "--model", "fast", "--data", str(data), "--out", str(tmp_path / "m"),
                        "--epochs", "1", "--samples-per-epoch", "16", "--no-progress"], 1000)
    _one_line_error(run, "train-proxemo")
    run = _run_limited(["train-rl", "--out", str(tmp_path / "rl"), "--timesteps", "128", "--n-steps", "64",
                        "--batch-size", "64", "--eval-every", "0", "--checkpoint-every", "64", "--no-progress"], 1000)
    _one_line_error(run, "train-rl")
    # eval: the JSON is not written, the finished episode stays in the journal for --resume.
    run = _run_limited(["eval", "--policy", "greedy", "--env", "proxemo_sim/Crossing-v3", "--episodes", "1",
                        "--json", str(tmp_path / "e.json"), "--no-progress"], 1000)
    _one_line_error(run, "eval")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data", "e.json.episodes.jsonl"]
