"""Attention over the neighbours in sensing range: an SB3 features extractor (issue 17).

The env's observation (:mod:`nfair_env.observations`) is the ownship block (``OWN_DIM`` = 13)
followed by K neighbour blocks of ``NEIGHBOUR_DIM`` = 8, the nearest first, each with its own
presence flag (entry 7: 1 present, 0 padding, and a padded block is all zero). A hook may append
E more ownship features at the end (a residual's reference action, E = 3; a schedule's choice
one-hot and CPA features). :class:`NeighbourAttention` reads that layout as a set:

* ``own`` = the first 13 entries and the last E, (B, 13 + E); ``tokens`` = the K blocks,
  (B, K, 8); ``mask`` = ``tokens[..., 7] > 0.5``, (B, K).
* ``e_own = phi_own(own)`` (B, d) and ``e_k = phi_tok(token_k)`` (B, K, d): two-layer ReLU
  MLPs; ``phi_tok`` is shared by every neighbour.
* one multi-head attention with the ownship as the query: per head h (d_h = d / H),
  ``q = W_q e_own``, ``k_k = W_k e_k``, ``v_k = W_v e_k``, weights ``a_k = softmax_k(q.k_k /
  sqrt(d_h))`` over the present neighbours only (an absent one gets weight exactly 0), pooled
  ``p = W_o concat_h(sum_k a_k v_k)`` (B, d), without bias, so that with no neighbour at all
  ``p = 0`` (no NaN).
* features = ``[e_own, p, log(1 + n_present)]``, (B, 2 d + 1): the count keeps the density,
  which the softmax normalises away.

The result does not depend on the order of the neighbour blocks nor on how many absent blocks
pad them: the weights have no K in their shapes, so the same network reads any K (a model
trained with K = 16 keeps its meaning with K = 32). The observation's K is given as
``n_neighbours`` (:func:`policy_kwargs_for` takes it from the training env).

Used through ``TrainConfig(features_extractor="attention")`` (docs/attention.md). A saved
model records the extractor by its name (``meta["features_extractor"]``), and the safe loader
(:mod:`training.safe_load`) rebuilds the class from :data:`FEATURES_EXTRACTORS`: nothing is
unpickled.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from nfair_env.observations import NEIGHBOUR_DIM, OWN_DIM
from nfair_env.validation import InputError, require_int

#: Index of the presence flag in a neighbour block.
PRESENT_INDEX = 7


def _mlp(n_in: int, d: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(n_in, d), nn.ReLU(), nn.Linear(d, d), nn.ReLU())


class NeighbourAttention(BaseFeaturesExtractor):
    """Ownship-query attention over the present neighbour blocks (module docstring).

    Args:
        observation_space: the learner's Box, shape (13 + 8 K + E,).
        n_neighbours: K, the neighbour blocks in the observation, in [0, 1000].
        embed_dim: d, the width of every embedding, in [1, 4096], divisible by ``n_heads``.
        n_heads: H, attention heads, in [1, 64].

    ``forward(obs (B, D)) -> (B, 2 d + 1)`` float32.
    """

    def __init__(self, observation_space: spaces.Box, n_neighbours: int, embed_dim: int = 64, n_heads: int = 4) -> None:
        require_int("n_neighbours", n_neighbours, min_value=0, max_value=1000)
        require_int("embed_dim", embed_dim, min_value=1, max_value=4096)
        require_int("n_heads", n_heads, min_value=1, max_value=64)
        if embed_dim % n_heads:
            raise InputError("embed_dim", f"embed_dim ({embed_dim}) must be a multiple of n_heads ({n_heads})")
        if len(observation_space.shape) != 1:
            raise InputError("observation_space", f"a flat Box is needed, got shape {observation_space.shape}")
        dim = int(observation_space.shape[0])
        extra = dim - OWN_DIM - n_neighbours * NEIGHBOUR_DIM
        if extra < 0:
            raise InputError(
                "n_neighbours",
                f"n_neighbours={n_neighbours} needs observations of at least "
                f"{OWN_DIM + n_neighbours * NEIGHBOUR_DIM} entries, got {dim}",
            )
        super().__init__(observation_space, features_dim=2 * embed_dim + 1)
        self.n_neighbours, self.extra, self.embed_dim, self.n_heads = n_neighbours, extra, embed_dim, n_heads
        self.own = _mlp(OWN_DIM + extra, embed_dim)
        self.token = _mlp(NEIGHBOUR_DIM, embed_dim)
        self.q = nn.Linear(embed_dim, embed_dim)
        self.k = nn.Linear(embed_dim, embed_dim, bias=False)  # a key bias cancels in the softmax
        self.v = nn.Linear(embed_dim, embed_dim, bias=False)
        self.out = nn.Linear(embed_dim, embed_dim, bias=False)  # no bias: no neighbour pools to 0

    def split(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(own (B, 13 + E), tokens (B, K, 8), mask (B, K) bool) of observations (B, D)."""
        end = OWN_DIM + self.n_neighbours * NEIGHBOUR_DIM
        own = torch.cat([obs[:, :OWN_DIM], obs[:, end:]], dim=1)
        tokens = obs[:, OWN_DIM:end].reshape(obs.shape[0], self.n_neighbours, NEIGHBOUR_DIM)
        return own, tokens, tokens[..., PRESENT_INDEX] > 0.5

    def weights(self, obs: torch.Tensor) -> torch.Tensor:
        """Attention weights (B, H, K): over the present neighbours they sum to 1 per head, 0 elsewhere."""
        return self._attend(obs)[1]

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self._attend(obs)[0]

    def _attend(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        own, tokens, mask = self.split(obs)
        b, h = obs.shape[0], self.n_heads
        d = self.embed_dim
        dh = d // h
        e_own = self.own(own)  # (B, d)
        e_tok = self.token(tokens)  # (B, K, d)
        # q_h . (W_k e_k)_h = (W_k,h^T q_h) . e_k: the key projection folded into the query, and
        # sum_k a_hk (W_v e_k)_h = W_v,h (sum_k a_hk e_k): the value one after the pooling
        # (the same attention, without K d x d products per row)
        q = self.q(e_own).reshape(b, h, dh)
        qk = torch.einsum("bhj,hjd->bhd", q, self.k.weight.reshape(h, dh, d))
        scores = torch.einsum("bkd,bhd->bhk", e_tok, qk) / math.sqrt(dh)  # (B, H, K)
        m = mask[:, None, :]
        scores = scores.masked_fill(~m, torch.finfo(scores.dtype).min)
        # an absent neighbour: exp(min - max) is exactly 0; none present: uniform, then zeroed
        a = torch.softmax(scores, dim=-1) * m
        z = torch.einsum("bhk,bkd->bhd", a, e_tok)  # (B, H, d), 0 if none
        heads = torch.einsum("bhd,hjd->bhj", z, self.v.weight.reshape(h, dh, d))  # (B, H, dh)
        pooled = self.out(heads.reshape(b, d))  # (B, d), 0 if none
        count = torch.log1p(mask.sum(1, keepdim=True).to(obs.dtype))
        return torch.cat([e_own, pooled, count], dim=1), a


#: Features extractors a model may name (``meta["features_extractor"]``); the safe loader's allow-list.
FEATURES_EXTRACTORS: dict[str, type[BaseFeaturesExtractor]] = {"attention": NeighbourAttention}


def extractor_class(name: str) -> type[BaseFeaturesExtractor]:
    """The extractor class registered as ``name`` (:data:`FEATURES_EXTRACTORS`).

    Raises:
        InputError: an unknown name (the allowed ones listed).
    """
    try:
        return FEATURES_EXTRACTORS[name]
    except (KeyError, TypeError):
        raise InputError(
            "features_extractor", f"features_extractor must be one of {sorted(FEATURES_EXTRACTORS)}, got {name!r}"
        ) from None


def policy_kwargs_for(name: str, policy_kwargs: Mapping[str, Any], base_obs_dim: int) -> tuple[dict, dict]:
    """(SB3 policy kwargs with the class, JSON-ready kwargs to record) for extractor ``name``.

    Args:
        name: a key of :data:`FEATURES_EXTRACTORS`. policy_kwargs: the run's policy kwargs (an
            optional ``features_extractor_kwargs`` dict among them: ``embed_dim``, ``n_heads``).
        base_obs_dim: the env's own observation length (13 + 8 K, before a hook's extension),
            from which K is taken unless ``features_extractor_kwargs`` gives ``n_neighbours``.
    """
    cls = extractor_class(name)
    fk = dict(policy_kwargs.get("features_extractor_kwargs") or {})
    fk.setdefault("n_neighbours", (int(base_obs_dim) - OWN_DIM) // NEIGHBOUR_DIM)
    recorded = {**dict(policy_kwargs), "features_extractor_kwargs": fk}
    recorded.pop("features_extractor_class", None)
    return {**recorded, "features_extractor_class": cls}, recorded


__all__ = ["FEATURES_EXTRACTORS", "NeighbourAttention", "PRESENT_INDEX", "extractor_class", "policy_kwargs_for"]
