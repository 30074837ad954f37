"""The files a trained policy is made of, read strictly: ``model.zip`` (Stable-Baselines3),
``config.json`` and ``vecnormalize.pkl`` beside it.

Every reader names the file and says what it expected; a file that is absent where it is
optional (``config.json``, ``vecnormalize.pkl``) is not an error.
"""

from __future__ import annotations

import json
import pickle
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym

#: ``config.json`` keys a training writes that a later command reads, and their types
CONFIG_TYPES: dict[str, type | tuple[type, ...]] = {
    "algo": str, "task": str, "filter": str, "env_kwargs": dict, "n_envs": int,
    "seed": int, "normalize": bool, "vec_env": str, "timesteps": int, "algo_kwargs": dict,
    "eval_freq": int}


def check_model(path: str | Path) -> Path:
    """``path`` is a Stable-Baselines3 model: a zip file holding its ``data`` entry."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"model {str(path)!r} does not exist")
    if not path.is_file():
        raise ValueError(f"model {str(path)!r} is not a file")
    if not zipfile.is_zipfile(path):
        raise ValueError(f"model {str(path)!r} is not a Stable-Baselines3 model (not a zip "
                         "file)")
    try:
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
            bad = z.testzip()
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise ValueError(f"model {str(path)!r} is a damaged zip file ({exc})") from None
    if "data" not in names:
        raise ValueError(f"model {str(path)!r} is not a Stable-Baselines3 model (a zip "
                         f"without its 'data' entry; it holds {sorted(names)[:5]})")
    if bad is not None:
        raise ValueError(f"model {str(path)!r} is damaged (entry {bad!r} fails its CRC)")
    return path


def read_config(model: str | Path) -> dict[str, Any]:
    """The ``config.json`` saved beside ``model`` (``{}`` when there is none), checked: a
    JSON object whose known keys (:data:`CONFIG_TYPES`) have their types."""
    cfg = Path(model).parent / "config.json"
    if not cfg.exists():
        return {}
    try:
        data = json.loads(cfg.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise ValueError(f"{cfg}: not a text file ({exc.reason} at byte {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{cfg}: not JSON ({exc.msg} at line {exc.lineno} column "
                         f"{exc.colno})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{cfg}: must hold a JSON object, got {type(data).__name__}")
    for key, kind in CONFIG_TYPES.items():
        value = data.get(key)
        if value is None:
            continue
        ok = isinstance(value, kind) and not (kind is int and isinstance(value, bool))
        if not ok:
            raise ValueError(f"{cfg}: {key!r} must be a {getattr(kind, '__name__', kind)}, "
                             f"got {value!r}")
    return data


def read_vecnormalize(path: str | Path, venv):
    """Stable-Baselines3's ``VecNormalize`` statistics in ``path``, attached to ``venv``."""
    from stable_baselines3.common.vec_env import VecNormalize

    path = Path(path)
    try:
        with open(path, "rb") as fh:
            stats = pickle.load(fh)
    except (pickle.UnpicklingError, EOFError, AttributeError, ImportError,
            ValueError, IndexError) as exc:
        raise ValueError(f"{path}: not the VecNormalize statistics of a training "
                         f"({type(exc).__name__}: {exc})") from None
    if not isinstance(stats, VecNormalize):
        raise ValueError(f"{path}: holds a {type(stats).__name__}, not VecNormalize "
                         "statistics")
    stats.set_venv(venv)
    return stats


class NormalizedPolicy:
    """A saved model behind SB3's ``predict``, normalising observations with the
    ``VecNormalize`` statistics it was trained with."""

    def __init__(self, model, vecnormalize) -> None:
        self.model, self.norm = model, vecnormalize

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return self.model.predict(self.norm.normalize_obs(obs), state, episode_start,
                                  deterministic)


def sb3_class(algo: str):
    import stable_baselines3 as sb3

    classes = {"ppo": sb3.PPO, "sac": sb3.SAC}
    if algo not in classes:
        raise ValueError(f"algo must be one of {list(classes)}, got {algo!r}")
    return classes[algo]


def load_policy_model(path: str | Path, algo: str, **kwargs):
    """``algo``'s ``load`` of the checked model ``path``; SB3's own refusals (a model of
    another algorithm, missing data) become errors naming the file."""
    path = check_model(path)
    try:
        return sb3_class(algo).load(path, device="cpu", **kwargs)
    except (AssertionError, KeyError, ValueError, TypeError, RuntimeError, EOFError,
            pickle.UnpicklingError, zipfile.BadZipFile) as exc:
        raise ValueError(f"model {str(path)!r} cannot be loaded as {algo} "
                         f"({type(exc).__name__}: {exc})") from None


def load_model(path: str | Path, env: gym.Env | None = None):
    """Load a saved model (the algorithm from ``config.json`` beside it). A model trained
    with ``normalize`` comes back as a policy that normalises its input with the saved
    ``vecnormalize.pkl``; that needs the ``env`` it will act in."""
    path = check_model(path)
    model = load_policy_model(path, read_config(path).get("algo", "ppo"))
    stats = path.parent / "vecnormalize.pkl"
    if not stats.exists():
        return model
    if env is None:
        raise ValueError(f"{path} was trained with VecNormalize: pass the env to load_model")
    from stable_baselines3.common.vec_env import DummyVecEnv

    norm = read_vecnormalize(stats, DummyVecEnv([lambda: env]))
    norm.training, norm.norm_reward = False, False
    return NormalizedPolicy(model, norm)


__all__ = ["CONFIG_TYPES", "NormalizedPolicy", "check_model", "load_model",
           "load_policy_model", "read_config", "read_vecnormalize", "sb3_class"]
