"""A trained policy network as plain arrays, evaluated by a compiled kernel: no torch, no pickle.

A learned policy's deterministic action is a multilayer perceptron of the observation: hidden
layers ``h_{l+1} = act(W_l h_l + b_l)`` and a linear output ``a = W_L h_L + b_L``, clipped to the
action box. :class:`MlpPolicy` holds the ``W_l`` (``(out, in)``) and ``b_l`` as float64 arrays and
evaluates it with :func:`_mlp_kernel` in float64, each dot product summed in one fixed order (input
0 first) and no fast-math, so the same arrays give the same actions bit for bit in any process and
batch, on any x86-64 machine with the same numba and C library (``tanh`` is the C library's). A
torch policy computes in float32 and its kernels depend on the CPU; the two agree to about 1e-6.

On disk a policy is two files: ``<stem>.npz`` (the arrays, ``weight_0, bias_0, ...``, read with
``allow_pickle=False``) and ``<stem>.json`` (the format, the activation and the clip box). Reading
neither runs code, unlike an SB3 zip (a pickle). ``train.export`` writes them from an SB3 model or
an RLlib module.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
from numba import prange

from ._jit import jit_parallel, pick

#: The ``format`` of the JSON file, and its version.
MLP_FORMAT, MLP_VERSION = "vs-formation-env/mlp", 1
#: The hidden layers' activation: name -> the kernel's code.
ACTIVATIONS = {"tanh": 0, "relu": 1}


@jit_parallel
def _mlp_kernel(obs, columns, biases, activation, low, high, scratch, out):
    """``out[m] = clip(W_L act(... act(W_0 obs[m] + b_0) ...) + b_L, low, high)`` for every row m.

    :param columns: a tuple of the ``W_l`` transposed, ``(in, out)`` float64 (:attr:`MlpPolicy.columns`);
        ``biases``: a tuple of ``(out,)``.
    :param scratch: ``(M, 2, width)`` float64, ``width`` the widest layer (two rows per m, in turn).

    Output j of a layer is ``b_j + W_j0 x_0 + W_j1 x_1 + ...``, added in that order (input 0 first),
    for every j at once: input k's column is added to all outputs before input k + 1's, which the
    compiler turns into vector instructions without changing any output's order of additions."""
    n_layers = len(columns)
    for m in prange(obs.shape[0]):
        src, dst = scratch[m, 0], scratch[m, 1]
        for k in range(obs.shape[1]):
            src[k] = obs[m, k]
        for layer in range(n_layers):
            wt, b = columns[layer], biases[layer]
            n_in, n_out = wt.shape
            for j in range(n_out):
                dst[j] = b[j]
            for k in range(n_in):
                x = src[k]
                col = wt[k]
                for j in range(n_out):
                    dst[j] += col[j] * x
            if layer < n_layers - 1:
                for j in range(n_out):
                    if activation == 0:
                        dst[j] = math.tanh(dst[j])
                    elif dst[j] < 0.0:
                        dst[j] = 0.0
            src, dst = dst, src
        for j in range(out.shape[1]):
            out[m, j] = min(max(src[j], low), high)


@dataclass(frozen=True, eq=False)
class MlpPolicy:
    """A policy network's arrays (see the module docstring); ``predict`` as SB3's, so that
    ``train.policy.LearnedPolicy`` drives it in place of a torch model.

    :param weights: ``W_0 .. W_L``, each ``(out, in)``; ``biases``: ``b_0 .. b_L``, each ``(out,)``.
    :param activation: of the hidden layers, a key of :data:`ACTIVATIONS`.
    :param low: ``high``: the action box the output is clipped to.
    :param num_timesteps: the agent-steps the policy was trained for (as SB3's models say it).
    """

    weights: tuple
    biases: tuple
    activation: str = "tanh"
    low: float = -1.0
    high: float = 1.0
    num_timesteps: int = 0

    def __post_init__(self):
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {sorted(ACTIVATIONS)}, got {self.activation!r}")
        ws = tuple(np.ascontiguousarray(w, dtype=np.float64) for w in self.weights)
        bs = tuple(np.ascontiguousarray(b, dtype=np.float64) for b in self.biases)
        if not ws or len(ws) != len(bs):
            raise ValueError(f"a policy needs one bias per weight, got {len(ws)} weights and {len(bs)} biases")
        for k, (w, b) in enumerate(zip(ws, bs, strict=True)):
            if w.ndim != 2 or b.shape != (w.shape[0],):
                raise ValueError(f"layer {k}: weight must be (out, in) and bias (out,), got {w.shape} and {b.shape}")
            if k and w.shape[1] != ws[k - 1].shape[0]:
                raise ValueError(f"layer {k} takes {w.shape[1]} inputs but layer {k - 1} gives {ws[k - 1].shape[0]}")
            if not (np.isfinite(w).all() and np.isfinite(b).all()):
                raise ValueError(f"layer {k} holds a NaN or inf")
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.low < self.high):
            raise ValueError(f"the clip box must be finite with low < high, got [{self.low}, {self.high}]")
        for a in ws + bs:
            a.setflags(write=False)
        object.__setattr__(self, "weights", ws)
        object.__setattr__(self, "biases", bs)
        columns = tuple(np.ascontiguousarray(w.T) for w in ws)
        for a in columns:
            a.setflags(write=False)
        object.__setattr__(self, "columns", columns)

    @property
    def obs_size(self) -> int:
        return self.weights[0].shape[1]

    @property
    def act_size(self) -> int:
        return self.weights[-1].shape[0]

    def act(self, obs: np.ndarray) -> np.ndarray:
        """``(M, act_size)`` float64 actions of ``(M, obs_size)`` observations."""
        obs = np.asarray(obs)
        if obs.ndim != 2 or obs.shape[1] != self.obs_size:
            raise ValueError(f"observations must be (M, {self.obs_size}), got {obs.shape}")
        width = max(self.obs_size, *(w.shape[0] for w in self.weights))
        out = np.empty((obs.shape[0], self.act_size))
        scratch = np.empty((obs.shape[0], 2, width))
        kernel = pick(_mlp_kernel, obs.shape[0])
        kernel(obs, self.columns, self.biases, ACTIVATIONS[self.activation], self.low, self.high, scratch, out)
        return out

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        """SB3's ``predict``: ``(actions, None)``. Only the deterministic action exists here."""
        if not deterministic:
            raise ValueError("an exported policy has only its deterministic action (the mean)")
        return self.act(obs), None

    def save(self, stem: str) -> tuple[str, str]:
        """Write ``<stem>.npz`` and ``<stem>.json``; returns their paths."""
        from .io import atomic_path, write_json

        arrays = {f"weight_{k}": w for k, w in enumerate(self.weights)}
        arrays.update({f"bias_{k}": b for k, b in enumerate(self.biases)})
        npz, meta = stem + ".npz", stem + ".json"
        with atomic_path(npz) as tmp, open(tmp, "wb") as fh:  # whole or not at all, as every output here
            np.savez(fh, **arrays)
        info = {"format": MLP_FORMAT, "version": MLP_VERSION, "activation": self.activation}
        info.update(layers=len(self.weights), low=self.low, high=self.high, num_timesteps=int(self.num_timesteps))
        write_json(meta, info)
        return npz, meta

    @classmethod
    def load(cls, stem: str) -> MlpPolicy:
        """The policy saved at ``stem`` (``<stem>.json`` and ``<stem>.npz``; a path ending in either
        names the pair); a ValueError that names the file when either is missing or not of this format."""
        stem = (
            stem[: -len(".npz")] if stem.endswith(".npz") else stem[: -len(".json")] if stem.endswith(".json") else stem
        )
        meta_path, npz_path = stem + ".json", stem + ".npz"
        try:
            with open(meta_path, encoding="utf-8") as fh:
                meta = json.load(fh)
        except (OSError, ValueError) as exc:
            raise ValueError(f"{meta_path}: not a readable policy description ({type(exc).__name__})") from None
        if not isinstance(meta, dict) or meta.get("format") != MLP_FORMAT or meta.get("version") != MLP_VERSION:
            raise ValueError(f"{meta_path}: not a policy of format {MLP_FORMAT!r} version {MLP_VERSION}")
        layers = meta.get("layers")
        if isinstance(layers, bool) or not isinstance(layers, int) or layers < 1:
            raise ValueError(f"{meta_path}: 'layers' must be an integer >= 1, got {layers!r}")
        try:
            with np.load(npz_path, allow_pickle=False) as data:
                weights = tuple(data[f"weight_{k}"] for k in range(layers))
                biases = tuple(data[f"bias_{k}"] for k in range(layers))
        except (OSError, KeyError, ValueError) as exc:
            raise ValueError(f"{npz_path}: not the arrays of a {layers}-layer policy ({exc})") from None
        try:
            low, high, steps = float(meta.get("low")), float(meta.get("high")), int(meta.get("num_timesteps", 0))
            return cls(weights, biases, meta.get("activation"), low, high, steps)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{stem}: {exc}") from None
