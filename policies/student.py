"""The distilled-MPC student network: a small MLP whose output is bounded by the actuator limits.

:class:`DistilledMLP` maps the 15-float observation to an action: features [q_goal - q, qd, q],
standardized with statistics of its training data, tanh hidden layers, and a ``tanh`` output scaled by
the actuator limits, so |u_i| <= u_max_i holds by construction. :func:`load_student` reads a checkpoint
(weights only, nothing unpickled); the training pipeline that makes one is ``studies.distill``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray
from torch import nn

from reachboom_gym.config import split_observation

FloatArray = NDArray[np.float64]

#: Number of input features of the student: q_goal - q (3), qd (3), q (3).
N_FEATURES = 9
#: ``kind`` tag of a distilled-student checkpoint.
CHECKPOINT_KIND = "distilled_mlp"


def features(obs: ArrayLike) -> FloatArray:
    """Student input features (..., 9) of observations (..., 15): [q_goal - q, qd, q]."""
    o = split_observation(obs)
    return np.concatenate((o["q_goal"] - o["q"], o["qd"], o["q"]), axis=-1)


class DistilledMLP(nn.Module):
    """obs (B, 15) -> action (B, 3) = u_max * tanh(MLP(standardized features)).

    Every layer, the output included, ends in tanh, so |action_i| <= u_max_i by construction.

    Args:
        u_max: actuator limits (3,) in the action's units.
        hidden: hidden layer widths.
        feature_mean, feature_std: standardization (9,) of :func:`features`.
    """

    def __init__(
        self,
        u_max: ArrayLike,
        hidden: tuple[int, ...] = (64, 64),
        feature_mean: ArrayLike | None = None,
        feature_std: ArrayLike | None = None,
    ) -> None:
        super().__init__()
        self.hidden = tuple(int(h) for h in hidden)
        mean = np.zeros(N_FEATURES) if feature_mean is None else np.asarray(feature_mean, dtype=float)
        std = np.ones(N_FEATURES) if feature_std is None else np.asarray(feature_std, dtype=float)
        self.u_max: torch.Tensor
        self.feature_mean: torch.Tensor
        self.feature_std: torch.Tensor
        self.register_buffer("u_max", torch.as_tensor(np.asarray(u_max, dtype=float), dtype=torch.float64))
        self.register_buffer("feature_mean", torch.as_tensor(mean, dtype=torch.float64))
        self.register_buffer("feature_std", torch.as_tensor(std, dtype=torch.float64))
        layers: list[nn.Module] = []
        width = N_FEATURES
        for h in self.hidden:
            layers += [nn.Linear(width, h, dtype=torch.float64), nn.Tanh()]
            width = h
        layers.append(nn.Linear(width, 3, dtype=torch.float64))
        self.net = nn.Sequential(*layers)
        self._np_layers: list[tuple[FloatArray, FloatArray]] = []
        self._np_bufs: list[FloatArray] = []  # numpy_forward's single-row path (refresh_numpy)
        self._np_aug: list[FloatArray] = []

    def normalized(self, obs: torch.Tensor) -> torch.Tensor:
        """Actions / u_max in [-1, 1], (B, 3), for observations (B, 15) (float64 tensors)."""
        q, qd, qg = obs[:, 0:3], obs[:, 3:6], obs[:, 6:9]
        f = torch.cat((qg - q, qd, q), dim=1)
        return torch.tanh(self.net((f - self.feature_mean) / self.feature_std))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Actions (B, 3) in the action's units for observations (B, 15)."""
        return self.normalized(obs.to(torch.float64)) * self.u_max

    def refresh_numpy(self) -> None:
        """Copy the weights into numpy for :meth:`numpy_forward` (done after every fit and load).

        The features are linear in the observation, f = obs @ F (F (15, 9)), and so is their
        standardization, so both fold into the first layer: h1 = tanh(obs @ W0' + b0') with
        W0' = F diag(1/std) W0 and b0' = b0 - (mean/std) @ W0.
        """
        lin = [m for m in self.net if isinstance(m, nn.Linear)]
        layers = [(m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy()) for m in lin]
        f = np.zeros((15, N_FEATURES))
        for i in range(3):
            f[6 + i, i], f[i, i] = 1.0, -1.0  # q_goal - q
            f[3 + i, 3 + i] = 1.0  # qd
            f[i, 6 + i] = 1.0  # q
        inv_std = 1.0 / self.feature_std.numpy()
        w0, b0 = layers[0]
        first = (
            np.ascontiguousarray(f @ (inv_std[:, None] * w0)),
            b0 - (self.feature_mean.numpy() * inv_std) @ w0,
        )
        self._np_layers = [first, *layers[1:]]
        self._np_umax = self.u_max.numpy().copy()
        # single-row path: each layer's output row (1, width + 1) ends in a constant 1, and the layers
        # after the first take their bias as the last row of the weights, [W; b]
        self._np_bufs = [np.ones((1, w.shape[1] + 1)) for w, _ in self._np_layers]
        self._np_aug = [np.ascontiguousarray(np.vstack((w, b[None]))) for w, b in self._np_layers[1:]]

    def numpy_forward(self, obs: FloatArray) -> FloatArray:
        """:meth:`forward` in numpy float64, obs (B, 15) -> actions (B, 3): same numbers, no torch.

        One observation (B = 1, the controller's call) runs through preallocated layer buffers (``dot``
        and ``tanh`` with ``out=``, no temporary per layer; after the first layer the bias enters as the
        product's last term, [h, 1] @ [W; b]: h @ W + b to round-off, and bit for bit on 20,000 random rows
        with the BLAS of the machine that measured it); the result is a fresh (1, 3) array.
        """
        if not self._np_layers:
            self.refresh_numpy()
        if obs.shape[0] == 1 and obs.dtype == np.float64:
            (w0, b0), bufs = self._np_layers[0], self._np_bufs
            h = bufs[0][:, :-1]
            np.dot(obs, w0, out=h)
            np.add(h, b0, out=h)
            np.tanh(h, out=h)
            for w_aug, src, dst in zip(self._np_aug, bufs[:-1], bufs[1:], strict=True):
                h = dst[:, :-1]
                np.dot(src, w_aug, out=h)  # [h, 1] @ [W; b]: the bias as the product's last term
                np.tanh(h, out=h)
            return np.multiply(h, self._np_umax)
        h = obs
        for w, b in self._np_layers:
            h = h @ w
            h += b
            np.tanh(h, out=h)
        return h * self._np_umax


def save_student(student: DistilledMLP, path: str | Path, config: dict[str, Any] | None = None) -> Path:
    """Save a student to ``path`` (.pt: kind, hidden, u_max, state_dict) and ``config`` as JSON beside it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(
        {
            "kind": CHECKPOINT_KIND,
            "hidden": list(student.hidden),
            "u_max": student.u_max.tolist(),
            "state_dict": student.state_dict(),
        },
        path,
    )
    if config is not None:
        path.with_suffix(".json").write_text(json.dumps(config, indent=2, default=str) + "\n")
    return path


def load_student(path: str | Path) -> DistilledMLP:
    """Load a student saved by :func:`save_student` (weights only; no code is unpickled)."""
    ckpt = torch.load(Path(path), map_location="cpu", weights_only=True)
    if not isinstance(ckpt, dict) or ckpt.get("kind") != CHECKPOINT_KIND:
        raise ValueError(f"{path} is not a distilled-student checkpoint (kind {CHECKPOINT_KIND!r})")
    student = DistilledMLP(ckpt["u_max"], tuple(ckpt["hidden"]))
    student.load_state_dict(ckpt["state_dict"])
    student.eval()
    student.refresh_numpy()
    return student
