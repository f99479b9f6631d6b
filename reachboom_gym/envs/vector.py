"""Native numpy-batched vector env of ReachBoom: one array operation steps all N boom tasks."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import ArrayLike, NDArray

from reachboom_gym.backends import Backend
from reachboom_gym.config import OBS_SIZE, EnvConfig
from reachboom_gym.envs import task
from reachboom_gym.envs.reach_boom import make_spaces
from reachboom_gym.envs.task import CONSTRAINT_NAMES, BackendSpec, GoalRegion
from reachboom_gym.envs.terms import ARRAY_OPS, TaskConstants, step_terms
from reachboom_gym.model import BoomParams, forward_kinematics

FloatArray = NDArray[np.float64]


class ReachBoomVectorEnv(VectorEnv[NDArray[np.float32], NDArray[np.float64], NDArray[np.float64]]):
    """N ReachBoom tasks stepped together with numpy; equal step for step to N single envs.

    Made by ``gym.make_vec("ReachBoom-v0", num_envs=N, vectorization_mode="vector_entry_point")`` (or
    ``"ReachBoomTorque-v0"``). Every keyword argument of :class:`~reachboom_gym.envs.ReachBoomEnv` is
    accepted (``plant`` included; ``render_mode`` only as None), plus ``num_envs``; the backend must
    step ``num_envs`` plants (``backend.num_envs``); the default is one batched ``SimBackend`` of the
    config's plant. The step's terms are :func:`reachboom_gym.envs.terms.step_terms`, the function the
    single env runs on floats, here on (N,) rows.

    Observations (N, 15) float32, actions (N, 3), rewards, ``terminated`` and ``truncated`` (N,) are
    those of the single env (the episode is truncated after ``max_episode_steps``). Seeding:
    ``reset(seed=s)`` seeds sub-env i like ``ReachBoomEnv.reset(seed=s + i)`` (a list of seeds seeds
    each), and later resets draw from the same per-env streams, as N single envs would.

    Autoreset is Gymnasium 1.x's ``NEXT_STEP`` mode (``metadata["autoreset_mode"]``): the step after a
    sub-env ends resets it, ignores its action and returns its first observation with reward 0 and
    ``terminated = truncated = False``. ``info`` holds the single env's keys as arrays over the envs,
    each with its ``_key`` mask (all True: every key is present every step), ``constraints`` as a dict
    of (N,) arrays, ``contact`` as (N, 3) int8; on a reset step a sub-env's entries are its reset info
    (zero actions).

    Reset options: ``init``/``goal`` (xyz, m) or ``init_q``/``goal_q`` (joints), each (3,) for all envs
    or (N, 3) per env.
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        *,
        dynamics: str = "accel",
        plant: str = "motor",
        gravity: str | float | None = None,
        actuator_limits: str | ArrayLike | None = None,
        dt: float = 0.1,
        substeps: int | None = None,
        max_episode_steps: int = 200,
        goal_region: GoalRegion | Mapping[str, Any] | None = None,
        goal_tolerance: float = 0.03,
        speed_tolerance: float = 0.05,
        reward: str = "paper",
        params: BoomParams | None = None,
        backend: BackendSpec = None,
        render_mode: str | None = None,
    ) -> None:
        if isinstance(num_envs, bool) or int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError(f"the vector env does not render; render_mode must be None, got {render_mode!r}")
        self.num_envs = int(num_envs)
        self.render_mode = None
        self.config: EnvConfig = task.build_config(
            dynamics=dynamics,
            plant=plant,
            gravity=gravity,
            actuator_limits=actuator_limits,
            dt=dt,
            substeps=substeps,
            max_episode_steps=max_episode_steps,
            goal_tolerance=goal_tolerance,
            speed_tolerance=speed_tolerance,
            reward=reward,
            params=params,
        )
        self.goal_region = task.resolve_goal_region(goal_region, self.config.params)
        self.backend: Backend = task.make_backend(backend, self.config, self.num_envs)
        self.single_action_space, self.single_observation_space = make_spaces(self.config)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        c, p = self.config, self.config.params
        n = self.num_envs
        self._k = TaskConstants.of(c)
        self._umax_col = np.ascontiguousarray(np.broadcast_to(np.asarray(c.u_max)[:, None], (3, n)))
        self._neg_umax_col = -self._umax_col
        self._qmin_col = np.asarray(p.q_min)[:, None]
        self._qmax_col = np.asarray(p.q_max)[:, None]
        self._accel = c.dynamics == "accel"
        self._q_start = task.start_joints(p)
        self._start_accepted = task.always_accepted(self._q_start, c, self.goal_region)
        self._cons_masks = ["_" + k for k in CONSTRAINT_NAMES]
        self._q_start_rows = np.tile(self._q_start, (n, 1))
        self._info_masks = ["_" + k for k in task.INFO_KEYS]
        n = self.num_envs
        self._sampler = task.GoalSampler(n, c, self.goal_region)
        self._xt = np.zeros((6, n))
        self._goal_t = np.zeros((6, n))  # rows q_goal (3), p_goal (3)
        self._goal32 = np.zeros((6, n), dtype=np.float32)  # _goal_t in float32: the observation's rows
        self._elapsed = np.zeros(n, dtype=np.int64)
        self._autoreset = np.zeros(n, dtype=bool)
        self._has_reset = False

    # ------------------------------------------------------------------------------------------ reset
    def reset(
        self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Reset all sub-envs; returns obs (N, 15) and info (see the class docstring)."""
        n = self.num_envs
        q_init, q_goal = self._reset_options(options)
        if seed is not None:
            if isinstance(seed, int | np.integer):
                seeds = [int(seed) + i for i in range(n)]
            else:
                seeds = [int(s) for s in seed]
            if len(seeds) != n:
                raise ValueError(f"reset needs one seed per env ({n}), got {len(seeds)}")
            self._sampler.set_rngs([seeding.np_random(s)[0] for s in seeds])
        elif not self._sampler.rngs:
            self._sampler.set_rngs([seeding.np_random(None)[0] for _ in range(n)])
        if q_goal is None:
            goals = self._sampler.sample(np.arange(n), q_init)
        else:
            goals = np.concatenate((q_goal, forward_kinematics(q_goal)), axis=1)
        self._set_goals(np.arange(n), goals)
        x0 = np.concatenate((q_init, np.zeros((n, 3))), axis=1)
        self._xt = np.ascontiguousarray(np.asarray(self.backend.reset(x0), dtype=np.float64).T)
        self._elapsed[:] = 0
        self._autoreset[:] = False
        self._has_reset = True
        obs, _, _, info = self._evaluate(
            self._xt,
            np.zeros((3, n)),
            np.zeros((n, 3)),
            self._xt[3:6],
            self._reset_contact(self._xt),
            np.zeros(n, dtype=bool),
            {},
        )
        return obs, info

    def _reset_contact(self, xt: FloatArray) -> NDArray[np.int8]:
        """Contact (N, 3) of states (6, N) at a reset: none on the motor plant, else read off the state."""
        if self.config.plant == "motor":
            return np.zeros((self.num_envs, 3), dtype=np.int8)
        return self._contact_of(xt)

    def _contact_of(self, xt: FloatArray) -> NDArray[np.int8]:
        """Contact (N, 3) int8 read off states (6, N): -1/+1 below/above the joint range (as one env)."""
        q = xt[0:3]
        return ((q > self._qmax_col).astype(np.int8) - (q < self._qmin_col).astype(np.int8)).T.copy()

    def _reset_options(self, options: Mapping[str, Any] | None) -> tuple[FloatArray, FloatArray | None]:
        opts = task.check_options(options)
        n, params = self.num_envs, self.config.params
        out: list[FloatArray | None] = []
        for cart, joint in (("init", "init_q"), ("goal", "goal_q")):
            key = cart if cart in opts else joint if joint in opts else None
            if key is None:
                out.append(None)
                continue
            if cart in opts and joint in opts:
                raise ValueError(f"reset options give both {cart!r} and {joint!r}; give one")
            v = np.asarray(opts[key], dtype=float)
            rows = np.broadcast_to(v, (n, 3)) if v.shape == (3,) else v
            if rows.shape != (n, 3):
                raise ValueError(f"options[{key!r}] must have shape (3,) or ({n}, 3), got {v.shape}")
            qs = [task.joints_from_option({key: r}, cart, joint, params) for r in rows]
            out.append(np.stack([q for q in qs if q is not None]))
        q_init = out[0] if out[0] is not None else np.tile(self._q_start, (n, 1))
        if out[1] is not None:
            task.check_holdable_goal(out[1], self.config)
        return q_init, out[1]

    def _set_goals(self, rows: NDArray[np.intp], goals: FloatArray) -> None:
        """Store goals [q_goal, p_goal] (M, 6) of the envs ``rows``."""
        gt = goals.T
        self._goal_t[:, rows] = gt
        self._goal32[:, rows] = gt

    # ------------------------------------------------------------------------------------------- step
    def step(  # type: ignore[override]
        self, actions: ArrayLike
    ) -> tuple[NDArray[np.float32], FloatArray, NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        """Step all sub-envs with ``actions`` (N, 3); see the class docstring for autoreset."""
        a = np.asarray(actions, dtype=np.float64)
        n = self.num_envs
        if a.shape != (n, 3):
            raise ValueError(f"actions must have shape ({n}, 3), got {a.shape}")
        if not math.isfinite(a.sum()) and not np.isfinite(a).all():
            bad = np.flatnonzero(~np.isfinite(a).all(axis=1))
            raise ValueError(f"actions must be finite; NaN/inf in envs {bad.tolist()}")
        if not self._has_reset:
            raise RuntimeError("call reset() before step()")
        at = np.ascontiguousarray(a.T)
        # Applied action, stored as (3, N) rows and handed out as its (N, 3) transpose.
        app_t = np.minimum(at, self._umax_col)
        np.maximum(app_t, self._neg_umax_col, out=app_t)
        clipped = (app_t != at).any(axis=0)
        requested = a.copy() if a is actions else a
        resets = np.flatnonzero(self._autoreset)
        if resets.size:
            app_t[:, resets] = 0.0
            requested[resets] = 0.0
            clipped[resets] = False
        prev_v = self._xt[3:6]
        x, binfo = self.backend.step(app_t.T)
        reported = binfo.get("contact")
        if resets.size:
            x = self._autoreset_rows(resets, np.asarray(x, dtype=np.float64))
        xt = np.ascontiguousarray(np.asarray(x, dtype=np.float64).T)
        self._xt = xt
        contact: NDArray[np.int8] = self._contact_of(xt) if reported is None else reported
        if self._accel:  # what the command asks of the joint speeds: qd + u dt
            demand = app_t * self.config.dt
            demand += prev_v
        else:  # the simulator's unsaturated speeds, else the measured ones
            qd = binfo.get("qd_demand")
            demand = xt[3:6] if qd is None else np.array(qd, dtype=np.float64).T
        if resets.size:
            contact = contact.copy() if contact is reported else contact
            contact[resets] = self._reset_contact(xt)[resets]
            demand = np.array(demand)
            demand[:, resets] = xt[3:6, resets]
        obs, reward, terminated, info = self._evaluate(xt, app_t, requested, demand, contact, clipped, binfo)
        elapsed = self._elapsed
        elapsed += 1
        truncated = elapsed >= self.config.max_episode_steps
        if resets.size:
            reward[resets] = 0.0
            terminated[resets] = False
            truncated[resets] = False
            elapsed[resets] = 0
        self._autoreset = terminated | truncated
        return obs, reward, terminated, truncated, info

    def _autoreset_rows(self, rows: NDArray[np.intp], x: FloatArray) -> FloatArray:
        q_init = self._q_start_rows[: rows.size]
        self._set_goals(rows, self._sampler.sample(rows, q_init, self._start_accepted))
        xt = np.ascontiguousarray(x.T)  # a (6, N) copy, so x0 below is F-ordered: no further transposes
        xt[:3, rows] = self._q_start[:, None]
        xt[3:, rows] = 0.0
        return np.asarray(self.backend.reset(xt.T), dtype=np.float64)

    def _evaluate(
        self,
        xt: FloatArray,
        app_t: FloatArray,
        requested: FloatArray,
        demand: FloatArray,
        contact: NDArray[np.int8],
        clipped: NDArray[np.bool_],
        binfo: dict[str, Any],
    ) -> tuple[NDArray[np.float32], FloatArray, NDArray[np.bool_], dict[str, Any]]:
        """Observation, reward, termination and info of states ``xt`` (6, N) after actions ``app_t`` (3, N).

        ``demand`` (3, N): the speeds the commands ask for; ``contact`` (N, 3). The terms come from
        :func:`reachboom_gym.envs.terms.step_terms` on rows, the function the single env runs on floats.
        """
        n = self.num_envs
        ct = contact.T  # rows per joint (contiguous for the simulator's contact)
        touching = (ct[0] | ct[1] | ct[2]) != 0
        t = step_terms(xt, self._goal_t, app_t, demand, touching, self._k, ARRAY_OPS)
        # Observations: float32 rows (15, N) filled row by row (contiguous casts), handed out as their
        # (N, 15) transpose (Fortran-ordered, as CartPole's native vector env hands out its state.T);
        # ~3x faster than writing (N, 15) columns
        rows = np.empty((OBS_SIZE, n), dtype=np.float32)
        rows[0:6] = xt
        rows[6:12] = self._goal32
        p = np.array(t.p_ee)  # (3, N)
        rows[12:15] = p
        obs = rows.T
        mask = np.ones(n, dtype=bool)
        cons = t.constraints
        cons.update(dict.fromkeys(self._cons_masks, mask))
        info = {
            "applied_action": app_t.T,
            "requested_action": requested,
            "clipped": clipped,
            "constraints": cons,
            "violation": t.violation,
            "out_of_range": t.out_of_range,
            "cost_state": t.cost_state,
            "cost_input": t.cost_input,
            "p_ee": p.T,
            "distance": t.distance,
            "is_success": t.success,
            "contact": contact,
            "backend": binfo,
        }
        info.update(dict.fromkeys(self._info_masks, mask))
        reward = t.reward if isinstance(t.reward, np.ndarray) else np.full(n, t.reward)
        return obs, reward, t.terminated, info

    # ------------------------------------------------------------------------------------ properties
    @property
    def state(self) -> FloatArray:
        """Joint states (N, 6) as last measured (a copy)."""
        return self._xt.T.copy()

    @property
    def q_goal(self) -> FloatArray:
        """Goal joints (N, 3)."""
        return self._goal_t[:3].T.copy()

    @property
    def p_goal(self) -> FloatArray:
        """Goal positions (N, 3), m."""
        return self._goal_t[3:].T.copy()

    def close_extras(self, **kwargs: Any) -> None:
        """Close the backend."""
        self.backend.close()
