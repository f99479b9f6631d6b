"""Learned policies behind the shared interface: SB3 models and torch modules.

:class:`LearnedPolicy` wraps a trained network so that the evaluation harness, SB3's
``evaluate_policy`` and the scripts run it exactly like PD, SCP or MPC: it takes the env's physical
15-float observations and returns physical actions (rad/s^2, rad/s^2, m/s^2 on ``ReachBoom-v0``).

Sources it loads (:meth:`LearnedPolicy.load`):

- an SB3 model ``.zip`` (PPO, SAC, TD3, ...; the algorithm is read from the file), with the
  ``VecNormalize`` statistics it was trained with (``vecnormalize.pkl``) applied to the observations by
  SB3's own ``VecNormalize.normalize_obs``, and the agent's [-1, 1] actions mapped back onto the limits
  by the inverse of Gymnasium's ``RescaleAction`` map. Models trained on ``ReachBoomGoal-v0`` (Dict
  observations, HER) get the Dict built from the 15 floats (:func:`goal_observation`);
- a distilled student checkpoint ``.pt`` (:mod:`policies.student`), evaluated in numpy;
- any ``torch.nn.Module`` (passed in, or a whole-module ``.pt``) mapping float observations (B, 15) to
  physical actions (B, 3);
- a shipped-model folder (``policies/models/<name>/``) with a ``config.json`` naming its files.

Loading needs the ``rl`` extra (SB3 and torch); without it :meth:`LearnedPolicy.load` raises
:class:`reachboom_gym.cli.MissingDependency` (a ``ModuleNotFoundError``) naming ``pip install -e ".[rl]"``.
"""

from __future__ import annotations

import json
import pickle
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from policies.base import BasePolicy, FloatArray, clip_speed_demand, env_config
from reachboom_gym.cli import require
from reachboom_gym.config import OBS_SLICES

#: Folder of the models shipped with the package.
MODELS_DIR = Path(__file__).resolve().parent / "models"

Actor = Callable[[FloatArray], FloatArray]


def goal_observation(obs: FloatArray, joint_state_only: bool = True) -> dict[str, np.ndarray]:
    """The goal-conditioned Dict observation of 15-float observations (B, 15), float32.

    ``achieved_goal`` is the end-effector position p_ee (B, 3) and ``desired_goal`` the goal position
    p_goal (B, 3), in m. ``observation`` is the joint state [q, qd] (B, 6) when ``joint_state_only``
    (what :class:`studies.training.JointStateGoalObservation` gives HER agents), else the whole
    observation (B, 15) (``ReachBoomGoal-v0`` itself).
    """
    o = np.asarray(obs, dtype=np.float32)
    return {
        "observation": o[:, 0:6].copy() if joint_state_only else o.copy(),
        "achieved_goal": o[:, OBS_SLICES["p_ee"]].copy(),
        "desired_goal": o[:, OBS_SLICES["p_goal"]].copy(),
    }


def goal_error_observation(obs: FloatArray) -> np.ndarray:
    """Observations (B, 15) -> (B, 21) float32: [obs, q_goal - q (rad, rad, m), p_goal - p_ee (m)].

    What ``studies.training.GoalErrorObservation`` gives agents trained with it (``observation:
    goal_error`` in a shipped model's ``config.json``).
    """
    o = np.asarray(obs, dtype=np.float32)
    q_err = o[:, OBS_SLICES["q_goal"]] - o[:, OBS_SLICES["q"]]
    p_err = o[:, OBS_SLICES["p_goal"]] - o[:, OBS_SLICES["p_ee"]]
    return np.concatenate([o, q_err, p_err], axis=1)


#: Observation maps of the shipped models (``config.json`` ``observation``): name -> (B, 15) -> (B, n).
OBSERVATION_MAPS: dict[str, Callable[[FloatArray], np.ndarray]] = {"goal_error": goal_error_observation}


#: Algorithm names (as in ``studies.training.ALGORITHMS``) -> SB3 class names.
_SB3_CLASSES = {"ppo": "PPO", "sac": "SAC", "sac_her": "SAC", "td3": "TD3", "a2c": "A2C", "ddpg": "DDPG"}
#: A saved attribute only each algorithm has, to recognize a bare .zip (checked in this order).
_SB3_MARKERS = (
    ("policy_delay", "TD3"),
    ("target_entropy", "SAC"),
    ("clip_range", "PPO"),
    ("gae_lambda", "A2C"),
)


#: SB3 ``load`` overrides for inference: a one-sample plain replay buffer instead of the training one
#: (HER's buffer would need the training env; keys the model does not have are ignored).
_INFERENCE_ONLY: dict[str, Any] = {"replay_buffer_class": None, "replay_buffer_kwargs": {}, "buffer_size": 1}


def _sb3_algorithm(path: Path, algo: str | None = None) -> type:
    """The SB3 algorithm class of the model at ``path``: from ``algo``, else recognized from the file."""
    import stable_baselines3 as sb3

    if algo is not None:
        if algo not in _SB3_CLASSES:
            raise ValueError(f"unknown algo {algo!r} for {path}; accepted: {sorted(_SB3_CLASSES)}")
        cls: type = getattr(sb3, _SB3_CLASSES[algo])
        return cls
    from stable_baselines3.common.save_util import load_from_zip_file

    data, _, _ = load_from_zip_file(path, load_data=True, device="cpu")
    for key, name in _SB3_MARKERS:
        if data is not None and key in data:
            found: type = getattr(sb3, name)
            return found
    raise ValueError(
        f"cannot tell which SB3 algorithm saved {path}; pass algo= (one of {sorted(_SB3_CLASSES)})"
    )


def _load_vecnormalize(path: Path) -> Any:
    """SB3 ``VecNormalize`` statistics saved by ``VecNormalize.save`` (no env attached; eval mode)."""
    with open(path, "rb") as f:
        vec_normalize = pickle.load(f)
    vec_normalize.training = False
    vec_normalize.norm_reward = False
    return vec_normalize


def _find_vecnormalize(model_path: Path) -> Path | None:
    """``vecnormalize.pkl`` next to an SB3 model, RL Zoo layout included, or None."""
    d = model_path.parent
    candidates = [d / "vecnormalize.pkl"]
    if model_path.stem == "best_model":
        candidates.insert(0, d / "best_vecnormalize.pkl")
    candidates += sorted(d.glob("*/vecnormalize.pkl"))
    return next((c for c in candidates if c.is_file()), None)


#: ``studies.training.ActionRepeat``'s default period, env steps per decision (an ``env_wrapper`` entry
#: that names the wrapper without ``repeat``).
DEFAULT_ACTION_REPEAT = 5


def _wrapper_names(hyperparams: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    """(name, kwargs) of each entry of an RL Zoo hyperparameter dict's ``env_wrapper`` list."""
    wrappers = hyperparams.get("env_wrapper") or []
    out = []
    for w in wrappers if isinstance(wrappers, list) else [wrappers]:
        if isinstance(w, dict):
            ((name, kwargs),) = w.items()
            out.append((str(name), dict(kwargs or {})))
        else:
            out.append((str(w), {}))
    return out


def action_repeat_of(hyperparams: dict[str, Any]) -> int:
    """The ``ActionRepeat`` period in an RL Zoo hyperparameter dict's ``env_wrapper`` list (1 if none)."""
    for name, kwargs in _wrapper_names(hyperparams):
        if name.endswith("ActionRepeat"):
            return int(kwargs.get("repeat", DEFAULT_ACTION_REPEAT))
    return 1


def observation_map_of(hyperparams: dict[str, Any]) -> str | None:
    """``goal_error`` when the ``env_wrapper`` list has ``GoalErrorObservation``, else None."""
    names = [name for name, _ in _wrapper_names(hyperparams)]
    return "goal_error" if any(n.endswith("GoalErrorObservation") for n in names) else None


def _zoo_wrappers(model_path: Path) -> dict[str, Any]:
    """``action_repeat`` and ``observation`` of a bare SB3 model in an RL Zoo run folder, read from the
    run's ``<env>/config.yml`` (RL Zoo's dump of its hyperparameters; ``{}`` when there is none)."""
    configs = sorted(model_path.parent.glob("*/config.yml"))
    if not configs:
        return {}
    yaml = require("yaml", f"reading the RL Zoo run configuration {configs[0]}")
    # RL Zoo dumps an OrderedDict of (key, value) pairs: a safe loader that reads that one python tag
    ZooLoader: Any = type("ZooLoader", (yaml.SafeLoader,), {})

    ZooLoader.add_constructor(
        "tag:yaml.org,2002:python/object/apply:collections.OrderedDict",
        lambda loader, node: dict(loader.construct_sequence(node, deep=True)[0]),
    )
    hyper = yaml.load(configs[0].read_text(), Loader=ZooLoader)  # noqa: S506 (a safe loader)
    return {"action_repeat": action_repeat_of(hyper), "observation": observation_map_of(hyper)}


def sb3_actor(
    model: Any, u_max: ArrayLike, vec_normalize: Any = None, observation: str | None = None
) -> Actor:
    """obs (B, 15) -> physical actions (B, 3) for an SB3 model trained under ``RescaleAction``.

    Args:
        model: SB3 algorithm (its action space is the agent's normalized box, e.g. [-1, 1]^3).
        u_max: actuator limits (3,) of the env the policy runs in.
        vec_normalize: ``VecNormalize`` whose observation statistics the model was trained with.
        observation: name of the observation map in :data:`OBSERVATION_MAPS` the model was trained
            with (e.g. ``goal_error``), or None for the plain 15 floats.
    """
    if observation is not None and observation not in OBSERVATION_MAPS:
        raise ValueError(f"unknown observation map {observation!r}; accepted: {sorted(OBSERVATION_MAPS)}")
    obs_map = OBSERVATION_MAPS[observation] if observation is not None else None
    from gymnasium import spaces

    high = np.asarray(u_max, dtype=float)
    low = -high
    a_low = np.asarray(model.action_space.low, dtype=float)
    a_high = np.asarray(model.action_space.high, dtype=float)
    is_dict = isinstance(model.observation_space, spaces.Dict)
    joint_only = is_dict and model.observation_space["observation"].shape == (6,)

    def act(obs: FloatArray) -> FloatArray:
        o: Any = goal_observation(obs, joint_only) if is_dict else np.asarray(obs, dtype=np.float32)
        if obs_map is not None:
            o = obs_map(o)
        if vec_normalize is not None:
            o = vec_normalize.normalize_obs(o)
        a, _ = model.predict(o, deterministic=True)
        a = np.clip(np.asarray(a, dtype=float), a_low, a_high)
        # Inverse of gymnasium.wrappers.RescaleAction(env, a_low, a_high): the env's physical box.
        return low + (high - low) * (a - a_low) / (a_high - a_low)

    return act


def torch_actor(module: Any) -> Actor:
    """obs (B, 15) -> actions (B, 3) of a torch module (numpy fast path for distilled students)."""
    from policies.student import DistilledMLP

    if isinstance(module, DistilledMLP):
        module.eval()
        module.refresh_numpy()
        return module.numpy_forward
    import torch

    module.eval()

    def act(obs: FloatArray) -> FloatArray:
        with torch.no_grad():
            out = module(torch.as_tensor(np.asarray(obs), dtype=torch.float32))
        return np.asarray(out.detach().cpu().numpy(), dtype=float)

    return act


#: Relative back-off of the speed shield's limit: the observation carries qd in float32 (relative
#: error <= 2**-24 ~ 6e-8), so a command computed to land exactly on qd_max from it can overshoot the
#: true limit by that much; 1e-6 (0.17 um/s on the boom) covers it with margin.
SHIELD_MARGIN = 1e-6


class LearnedPolicy(BasePolicy):
    """A trained network as a ReachBoom policy (see the module docstring).

    Args:
        actor: obs (B, 15) float64 -> physical actions (B, 3).
        u_max: actuator limits (3,).
        name: label for tables.
        meta: facts about the model (its ``config.json``: algorithm, training wall time, env steps, ...).
        clip: clip actions to the limits (skipped for distilled students, bounded by construction: their
            u_max * tanh output never exceeds the limits).
        speed_shield: (qd_max (3,), dt) of an ``accel`` env, or None: clip each action into the box
            |qd + u dt| <= qd_max (and |u| <= u_max), so the command never asks a joint for more than its
            speed limit. :meth:`from_env` turns it on for distilled students on ``accel`` envs: a student
            imitates the safe MPC, which plans on that speed limit, to within its fitting error, and the
            shield keeps that error from asking the motors for more than the limit (it moves the command
            only where the student's would violate). RL baselines run without it unless asked, so their
            own violations are what the comparison reports.
        action_repeat: env steps each network action is held for (the decision period the model was
            trained with, ``studies.training.ActionRepeat``; a shipped model's ``config.json`` records
            it). The policy is then stateful per env row: a row asks the network on its first step and
            every ``action_repeat`` steps after, and :meth:`reset` (or ``episode_start``) restarts the
            count. The speed shield, when on, acts on every env step (on the held action).
    """

    def __init__(
        self,
        actor: Actor,
        u_max: ArrayLike,
        name: str = "learned",
        meta: dict[str, Any] | None = None,
        clip: bool = True,
        speed_shield: tuple[ArrayLike, float] | None = None,
        action_repeat: int = 1,
    ) -> None:
        super().__init__(u_max, clip=clip)
        self.action_repeat = _action_repeat(action_repeat)
        self._held = np.zeros((0, 3))  # (B, 3) held actions
        self._age = np.zeros(0, dtype=np.int64)  # (B,) env steps since each row's network call
        self.actor = actor
        self.name = name
        self.meta: dict[str, Any] = dict(meta or {})
        self.speed_shield: tuple[FloatArray, float] | None = None
        if speed_shield is not None:
            qd_max, dt = np.asarray(speed_shield[0], dtype=float), float(speed_shield[1])
            if qd_max.shape != (3,) or not np.all(qd_max > 0) or not (np.isfinite(dt) and dt > 0):
                raise ValueError(f"speed_shield must be (qd_max (3,) > 0, dt > 0 s), got {speed_shield!r}")
            self.speed_shield = (qd_max, dt)

    @classmethod
    def from_env(  # type: ignore[override]
        cls,
        env: Any,
        path: str | Path | None = None,
        *,
        module: Any = None,
        vecnormalize: str | Path | bool | None = None,
        name: str | None = None,
        speed_shield: bool | None = None,
    ) -> LearnedPolicy:
        """A learned policy for ``env``'s actuator limits, from ``path`` or a torch ``module``.

        Args:
            env: the env (its ``unwrapped.config`` gives u_max).
            path: shipped-model folder, SB3 ``.zip``, or ``.pt`` checkpoint; or the name of a folder in
                :data:`MODELS_DIR` (e.g. ``"sac"``).
            module: a torch module instead of ``path``.
            vecnormalize: SB3 ``VecNormalize`` file (default: found next to the model).
            name: table label (default: from the model's config or file name).
            speed_shield: clip commands to the joint-speed limits (see the class docstring); None: on for
                a distilled student on an ``accel`` env, off otherwise. Only the ``accel`` model has it.
        """
        cfg = env_config(env)
        u_max = np.asarray(cfg.u_max, dtype=float)
        if (path is None) == (module is None):
            raise ValueError("give exactly one of path (a model file or folder) and module (a torch module)")
        if module is not None:
            require("torch", "a torch-module policy")
            pol = cls(
                torch_actor(module), u_max, name or type(module).__name__, clip=not _bounded(module, u_max)
            )
        else:
            pol = cls.load(path, u_max, vecnormalize=vecnormalize, name=name)  # type: ignore[arg-type]
        if speed_shield is None:
            speed_shield = cfg.dynamics == "accel" and not pol.clip  # a distilled student (bounded output)
        if speed_shield:
            if cfg.dynamics != "accel":
                raise ValueError(
                    f"speed_shield needs the accel model (|qd + u dt| <= qd_max), got {cfg.dynamics!r}"
                )
            qd_max = np.asarray(cfg.params.qd_max, dtype=float) * (1.0 - SHIELD_MARGIN)
            pol.speed_shield = (qd_max, float(cfg.dt))
        return pol

    @classmethod
    def load(
        cls,
        path: str | Path,
        u_max: ArrayLike,
        *,
        vecnormalize: str | Path | bool | None = None,
        name: str | None = None,
        algo: str | None = None,
        observation: str | None = None,
    ) -> LearnedPolicy:
        """Load a model (see :meth:`from_env`) for actuator limits ``u_max`` (3,).

        ``vecnormalize``: a ``VecNormalize`` file; None looks next to an SB3 model; False means none.
        ``algo``: the SB3 algorithm (``ppo``, ``sac``, ...); None recognizes it from the file.
        ``observation``: the observation map an SB3 model was trained with (:data:`OBSERVATION_MAPS`).
        A bare SB3 model inside an RL Zoo run folder takes its ``action_repeat`` and observation map
        from the run's ``<env>/config.yml`` (the ``ActionRepeat`` / ``GoalErrorObservation`` wrappers).
        """
        p = Path(path)
        if not p.exists() and (MODELS_DIR / str(path)).is_dir():
            p = MODELS_DIR / str(path)
        if p.is_dir():
            return cls._load_folder(p, u_max, name)
        if not p.is_file():
            raise ValueError(f"no model at {path!r} (expected a .zip, a .pt or a model folder)")
        if p.suffix in (".zip", ".pt"):  # the rl extra, with its pip hint if absent
            require("stable_baselines3" if p.suffix == ".zip" else "torch", f"loading the model {p}")
        if p.suffix == ".zip":
            if vecnormalize is None:
                vn_path = _find_vecnormalize(p)
            else:
                vn_path = None if vecnormalize is False else Path(vecnormalize)  # type: ignore[arg-type]
            sb3_cls: Any = _sb3_algorithm(p, algo)
            model = sb3_cls.load(p, device="cpu", custom_objects=_INFERENCE_ONLY)
            vn = _load_vecnormalize(vn_path) if vn_path is not None else None
            zoo = _zoo_wrappers(p) if observation is None else {}  # a bare model in its run folder
            actor = sb3_actor(model, u_max, vn, observation or zoo.get("observation"))
            repeat = int(zoo.get("action_repeat", 1))
            return cls(actor, u_max, name or p.stem, {"source": str(p)}, action_repeat=repeat)
        if p.suffix == ".pt":
            module = _load_torch(p)
            bounded = _bounded(module, u_max)
            return cls(torch_actor(module), u_max, name or p.stem, {"source": str(p)}, clip=not bounded)
        raise ValueError(f"unknown model file type {p.suffix!r} for {p}; accepted: .zip (SB3), .pt (torch)")

    @classmethod
    def _load_folder(cls, folder: Path, u_max: ArrayLike, name: str | None) -> LearnedPolicy:
        cfg_path = folder / "config.json"
        if not cfg_path.is_file():
            raise ValueError(f"model folder {folder} has no config.json")
        meta = json.loads(cfg_path.read_text())
        model_file = folder / meta["model"]
        vn: Path | bool = folder / meta["vecnormalize"] if meta.get("vecnormalize") else False
        label = name or meta.get("name", folder.name)
        pol = cls.load(
            model_file,
            u_max,
            vecnormalize=vn,
            name=label,
            algo=meta.get("algo"),
            observation=meta.get("observation"),
        )
        pol.meta = {**meta, "source": str(folder)}
        pol.action_repeat = _action_repeat(meta.get("action_repeat", 1), f"{cfg_path}: ")
        return pol

    def _reset_index(self, index: int) -> None:
        if index < self._age.shape[0]:
            self._age[index] = 0

    def _reset_all(self) -> None:
        self._held = np.zeros((0, 3))
        self._age = np.zeros(0, dtype=np.int64)

    def _held_actions(self, obs: FloatArray) -> FloatArray:
        """The network's actions (B, 3), each asked for every ``action_repeat`` steps of its row."""
        if self.action_repeat == 1:
            return self.actor(obs)
        b = obs.shape[0]
        if self._age.shape[0] != b:  # a new batch size: every row starts a decision
            self._held, self._age = np.zeros((b, 3)), np.zeros(b, dtype=np.int64)
        due = self._age % self.action_repeat == 0
        if due.all():
            self._held = np.asarray(self.actor(obs), dtype=float).reshape(b, 3).copy()
        elif due.any():
            self._held[due] = np.asarray(self.actor(obs[due]), dtype=float).reshape(-1, 3)
        self._age += 1
        return self._held.copy()

    def _predict(self, obs: FloatArray) -> FloatArray:
        u = self._held_actions(obs)
        if self.speed_shield is None:
            return u
        qd_max, dt = self.speed_shield
        return clip_speed_demand(u, obs[:, 3:6], qd_max, dt, self.u_max)


def _action_repeat(value: Any, where: str = "") -> int:
    """``value`` as an action repeat (an integer >= 1), else ValueError (``where`` prefixes it)."""
    if int(value) != value or value < 1:
        raise ValueError(f"{where}action_repeat must be an integer >= 1, got {value!r}")
    return int(value)


def _bounded(module: Any, u_max: ArrayLike) -> bool:
    """True for a distilled student whose limits (u_max * tanh output) are within ``u_max``."""
    from policies.student import DistilledMLP

    return isinstance(module, DistilledMLP) and bool(
        np.all(module.u_max.numpy() <= np.asarray(u_max, dtype=float))
    )


def _load_torch(path: Path) -> Any:
    """A torch module from ``path``: a distilled-student checkpoint, else a whole pickled module."""
    import torch

    from policies.student import CHECKPOINT_KIND, load_student

    ckpt = torch.load(path, map_location="cpu", weights_only=False)
    if isinstance(ckpt, dict) and ckpt.get("kind") == CHECKPOINT_KIND:
        return load_student(path)
    if isinstance(ckpt, torch.nn.Module):
        return ckpt
    raise ValueError(f"{path} holds neither a distilled-student checkpoint nor a torch.nn.Module")


def shipped_models() -> list[str]:
    """Names of the model folders in :data:`MODELS_DIR` (each has a ``config.json``)."""
    if not MODELS_DIR.is_dir():
        return []
    return sorted(d.name for d in MODELS_DIR.iterdir() if (d / "config.json").is_file())


def register_shipped_models(prefix: str = "learned:") -> list[str]:
    """Register every shipped model in :mod:`policies.registry` as ``<prefix><name>``.

    Then ``make_policy("learned:sac", env)`` (and the evaluation harness, by name) loads it. Returns the
    registered names; already registered ones are left as they are.
    """
    from policies.registry import policy_names, register_policy

    names = []
    for n in shipped_models():
        key = prefix + n
        if key not in policy_names():
            register_policy(key, lambda env, _n=n, **kw: LearnedPolicy.from_env(env, MODELS_DIR / _n, **kw))
        names.append(key)
    return names
