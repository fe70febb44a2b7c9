"""Saved agents: a policy's weights as safetensors beside ``agent.json`` (what they are).

stable-baselines3's own ``.zip`` pickles parts of the model, and a file handed to us must never be
unpickled. So an agent folder holds ``policy.safetensors`` (the policy network's state dict) and
``agent.json`` (algorithm, environment id and arguments, policy arguments); loading rebuilds the
policy from the environment's spaces and copies the weights in.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

from proxemo_sim.files import atomic_write_text, first_line, read_json

AGENT_FILE = "agent.json"
WEIGHTS_FILE = "policy.safetensors"
ALGORITHMS = ("ppo", "sac")


def algorithm_class(name: str):
    from stable_baselines3 import PPO, SAC

    classes = {"ppo": PPO, "sac": SAC}
    if name not in classes:
        raise ValueError(f"unknown algorithm {name!r}; expected one of {', '.join(ALGORITHMS)}")
    return classes[name]


def save_agent(model, out: Path, algo: str, env_id: str, env_kwargs: dict, policy_kwargs: dict,
               extra: dict | None = None) -> None:
    """Write ``model``'s policy weights and description into the folder ``out``."""
    from proxemo_sim.files import write_safetensors

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_safetensors(out / WEIGHTS_FILE, model.policy.state_dict())
    description = {"algo": algo, "env_id": env_id, "env_kwargs": env_kwargs, "policy_kwargs": policy_kwargs,
                   **(extra or {})}
    atomic_write_text(out / AGENT_FILE, json.dumps(description, indent=2, sort_keys=True) + "\n")


class SavedAgent:
    """A trained agent with stable-baselines3's ``predict``; ``env_kwargs`` are what it was trained on."""

    def __init__(self, path: str | Path):
        import gymnasium as gym

        import proxemo_sim  # noqa: F401  (registers the environments)
        from proxemo_sim.files import read_safetensors
        from proxemo_sim.proxemo.checkpoint import check_tensors
        from proxemo_sim.rl.features import policy_kwargs_from_json

        self.path = Path(path)
        file = self.path / AGENT_FILE
        description = _read_description(self.path)
        self.algo: str = description["algo"]
        self.env_id: str = description["env_id"]
        self.env_kwargs: dict[str, Any] = description["env_kwargs"]
        self.policy_kwargs: dict[str, Any] = description["policy_kwargs"]  # as saved (JSON values)
        # How the policy's outputs map to the env's actions (rl/actions.py); older agents: identity.
        self.action_map: str = description.get("action_map", "identity")
        # Earlier scans beside the current one (rl/history.py), kept in predict's state; older agents: none.
        self.history = None
        if description.get("lidar_history") is not None:
            from proxemo_sim.rl.history import ScanHistory

            self.history = ScanHistory(**description["lidar_history"])
        if "observations" in self.env_kwargs:
            self.env_kwargs["observations"] = tuple(self.env_kwargs["observations"])
        try:
            # Only the spaces are needed here; an agent trained on an older version (v0) is still
            # loaded without Gymnasium's "out of date" warning, which is meant for whoever runs it.
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DeprecationWarning)
                env = gym.make(self.env_id, **self.env_kwargs)
        except (TypeError, ValueError) as exc:  # unknown or invalid environment arguments
            raise ValueError(f"{file}: env_kwargs do not make a {self.env_id} environment "
                             f"({first_line(exc)})") from None
        problem = _what_the_agent_lacks(self.action_map, self.history, description["policy_kwargs"],
                                        env.observation_space)
        if problem:
            env.close()
            raise ValueError(f"{file}: {problem}")
        if self.history is not None:
            from proxemo_sim.rl.history import LidarHistory

            env = LidarHistory(env, self.history.frames, self.history.stride, self.history.motion)
        try:
            policy_kwargs = policy_kwargs_from_json(description["policy_kwargs"])
            _check_network_size(file, env.observation_space, description["policy_kwargs"])
            self.model = algorithm_class(self.algo)("MultiInputPolicy", env, policy_kwargs=policy_kwargs,
                                                     device="cpu", verbose=0)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{file}: policy_kwargs do not build a {self.algo} policy ({first_line(exc)})") from None
        finally:
            env.close()
        weights_path = self.path / WEIGHTS_FILE
        weights = read_safetensors(weights_path)
        check_tensors(weights_path, weights, self.model.policy.state_dict(), f"the policy described in {AGENT_FILE}")
        self.model.policy.load_state_dict(weights, strict=True)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """SB3's ``predict``. An agent with a lidar history keeps its earlier scans in ``state`` (pass it back, with
        ``episode_start`` at each new episode, as for a recurrent policy)."""
        from proxemo_sim.rl.actions import map_action

        if self.history is None:
            action, state = self.model.predict(observation, state=state, episode_start=episode_start,
                                               deterministic=deterministic)
        else:
            from proxemo_sim.rl.history import with_history

            observation, state = with_history(observation, self.history, state, episode_start)
            action, _ = self.model.predict(observation, deterministic=deterministic)
        recent = state[0] if state is not None and action.ndim == 1 else state  # one observation: one row
        return map_action(self.action_map, action, observation, recent), state


def _what_the_agent_lacks(action_map: str, history, policy_kwargs: dict, observation_space) -> str:
    """Why an agent's action map or lidar history (a ScanHistory or None) cannot run on its observation ("" if they
    can)."""
    from proxemo_sim.rl.actions import CAUTION_GAP_STEPS, MAP_READS, MAPS_WITH_RECENT

    needed = MAP_READS[action_map]
    if action_map in MAPS_WITH_RECENT and (history is None or not history.motion
                                           or history.length <= CAUTION_GAP_STEPS):
        return (f"its action map {action_map!r} compares scans {CAUTION_GAP_STEPS} steps apart: it needs a "
                f"lidar_history with \"motion\": true holding more than {CAUTION_GAP_STEPS} scans (frames x stride)")
    if history is not None:
        if history.motion:
            needed = (*needed, "velocity")
        if policy_kwargs.get("features_extractor") != "social":
            return "lidar_history needs the social features extractor"
        needed = (*needed, "lidar")
    missing = sorted(set(needed) - set(observation_space.spaces) - {"lidar_history"})
    if missing:
        return (f"its action map {action_map!r} or lidar history reads the observation's {', '.join(missing)}, which "
                "its env_kwargs leave out")
    return ""


MAX_POLICY_WEIGHTS = 20_000_000  # 80 MB of float32: far above any agent here (the shipped ones: ~0.1 M)


def _check_network_size(file: Path, observation_space, policy_kwargs: dict) -> None:
    """Refuse, before allocating it, a network whose layers would hold more than ``MAX_POLICY_WEIGHTS`` weights,
    counting the flattened observation as the first layer's input (an upper bound for every extractor)."""
    import numpy as np

    width = sum(int(np.prod(space.shape)) for space in observation_space.spaces.values())
    arch = policy_kwargs.get("net_arch", [64, 64])
    stacks = list(arch.values()) if isinstance(arch, dict) else [arch, arch]  # actor and critic
    total = 0
    for layers in stacks:
        previous = width
        for units in layers:
            total += previous * int(units)
            previous = int(units)
    if total > MAX_POLICY_WEIGHTS:
        raise ValueError(f"{file}: the policy would hold about {total:,} weights (observation of {width} values, "
                         f"layers {arch}); at most {MAX_POLICY_WEIGHTS:,} are loaded")


def _is_json_argument(value) -> bool:
    """Plain JSON values only: numbers, strings, booleans, null and lists of them (no nested objects)."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return True
    return isinstance(value, list) and len(value) <= 64 and all(
        v is None or isinstance(v, (bool, int, float, str)) for v in value)


def _read_description(path: Path) -> dict:
    import gymnasium as gym

    file = path / AGENT_FILE
    if not path.is_dir():
        raise FileNotFoundError(f"agent folder {path} does not exist")
    if not file.is_file():
        raise FileNotFoundError(f"{file} not found; an agent folder holds {AGENT_FILE} and {WEIGHTS_FILE}")
    data = read_json(file)
    expected = {"algo": str, "env_id": str, "env_kwargs": dict, "policy_kwargs": dict}
    for key, kind in expected.items():
        if not isinstance(data, dict) or not isinstance(data.get(key), kind):
            raise ValueError(f"{file}: field {key!r} missing or not a {kind.__name__}; expected "
                             f"{', '.join(expected)}")
    if data["algo"] not in ALGORITHMS:
        raise ValueError(f"{file}: algo {data['algo']!r} unknown; expected one of {', '.join(ALGORITHMS)}")
    # Only registered ids: gymnasium imports the module of an id written "module:Env-v0".
    if data["env_id"] not in gym.registry:
        known = ", ".join(k for k in gym.registry if k.startswith("proxemo_sim/"))
        raise ValueError(f"{file}: env_id {data['env_id']!r:.80} is not a registered environment; expected one of "
                         f"{known}")
    bad = sorted(k for k, v in data["env_kwargs"].items() if not _is_json_argument(v))
    if bad:
        raise ValueError(f"{file}: env_kwargs {bad} must be numbers, strings, booleans or lists of them")
    if not isinstance(data["env_kwargs"].get("observations", []), list):
        raise ValueError(f"{file}: env_kwargs.observations must be a list of observation names")
    history = data.get("lidar_history")
    if history is not None:
        from proxemo_sim.rl.history import check_history

        if not isinstance(history, dict) or not {"frames", "stride"} <= set(history) <= {"frames", "stride", "motion"}:
            raise ValueError(f"{file}: lidar_history must be an object with frames, stride and optionally motion, got "
                             f"{history!r:.80}")
        check_history(history["frames"], history["stride"], f"{file}: lidar_history")
        if not isinstance(history.get("motion", False), bool):
            raise ValueError(f"{file}: lidar_history.motion must be true or false, got {history['motion']!r:.40}")
    from proxemo_sim.rl.actions import ACTION_MAPS

    if data.get("action_map", "identity") not in ACTION_MAPS:
        raise ValueError(f"{file}: action_map {data['action_map']!r:.40} unknown; expected one of "
                         f"{', '.join(ACTION_MAPS)}")
    return data


def load_agent(path: str | Path) -> SavedAgent:
    return SavedAgent(path)
