"""The policy network: encoder, GOAL backbone (mixed attention, ReZero, two node types) and the
paper's two-stage decoder (task, then one agent per required skill conditioned on the task).

Mixed attention (goal-backbone.md), per head h of size d, from sources x_n to targets y_m with
edge vectors z_nm:

    a_nm = Wx x_n + bx + Wz1 z_nm,   c_nm = Wy y_m + by + Wz2 z_nm,
    s_nm = 10 tanh(<a_nm, c_nm> / sqrt(d)),   softmax over the sources n,
    out_m = Wo concat_h(sum_n alpha_nm (Wv x_n + bv)).

Two implementations with the same parameters:

* ``naive``: materialises a and c as (B, H, N, M, d) tensors (the faithful computation);
* ``regrouped``: expands <a, c> = <a0_n, c0_m> + <a0_n, Wz2 z_nm> + <Wz1 z_nm, c0_m> +
  z_nm^T (Wz1^T Wz2) z_nm and computes each term with matrix products in the edge dimension e,
  never building a (B, H, N, M, d) tensor. Both give the same outputs (``tests``); the
  regrouped one is cheap when e is small (the ``cpu`` configuration keeps edges at e = 8).

The projections of each node set are computed once per layer and shared by the blocks that use
them (fused projections). A layer updates tasks by task->task (task-task edges) plus agent->task
(agent-task edges) attention and agents by agent->agent (no edges) plus task->agent; then a
feed-forward; both with ReZero residuals (scalars initialised to 0: every layer starts as the
identity). One attention module and one FF per layer are shared by the four blocks (as GOAL).

Decoder: task logits from an MLP of [final task embedding, current task features]; agent logits
from an MLP of [agent embedding, the chosen task's embedding, current agent features, current
agent-task features of the chosen task]. The current features let the decoder stay exact when
the backbone is re-run only every ``reencode`` steps. Invalid actions get a -1e9 logit from the
masks given by the environment.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
from torch import nn

from .features import n_features

NEG = -1e4  # masked attention score (scores are bounded by 10)
MASKED = -1e9  # masked logit (finite, so that gradients stay finite)


@dataclass
class ModelConfig:
    """Hyper-parameters of :class:`PolicyNet`."""

    n_skills: int = 4
    layers: int = 3
    heads: int = 4
    dim: int = 64
    ff: int = 256
    edge_dim: int = 8
    attention: str = "regrouped"  # or "naive"
    random_ids: bool = True
    reencode: int = 1  # backbone re-run every k construction steps (inference and training)
    features: int = 1  # the feature layout version (:mod:`.features`)
    # who picks the agents of the chosen task: "model" (the agent head) or "join" (the rule of
    # the -nd readings: per skill the lowest-index allowed agent there by the common start)
    agents: str = "model"

    def to_dict(self) -> dict:
        return asdict(self)


CONFIGS: dict[str, dict] = {
    # the paper's backbone: 9 layers, 8 heads, D = 128, FF = 512, edges in D dimensions
    "paper": {"layers": 9, "heads": 8, "dim": 128, "ff": 512, "edge_dim": 128,
              "attention": "naive"},
    # the same sizes with low-dimensional edges and regrouped attention
    "paper-lowedge": {"layers": 9, "heads": 8, "dim": 128, "ff": 512, "edge_dim": 8,
                      "attention": "regrouped"},
    # chosen by measurement on the 2-core CPU (learned/README.md)
    "cpu": {"layers": 3, "heads": 4, "dim": 64, "ff": 256, "edge_dim": 8,
            "attention": "regrouped", "reencode": 2},
    # tiny, for tests
    "tiny": {"layers": 1, "heads": 2, "dim": 16, "ff": 32, "edge_dim": 4,
             "attention": "regrouped"},
}


AGENT_CHOICES = ("model", "join")


def make_config(name: str, **overrides) -> ModelConfig:
    """A named configuration (``paper``, ``paper-lowedge``, ``cpu``, ``tiny``) with overrides."""
    if name not in CONFIGS:
        from matap.errors import MatapInputError

        raise MatapInputError(f"model: unknown configuration {name!r} (known: "
                              f"{', '.join(CONFIGS)})")
    kw = dict(CONFIGS[name])
    kw.update({k: v for k, v in overrides.items() if v is not None})
    if kw.get("agents", "model") not in AGENT_CHOICES:
        from matap.errors import MatapInputError

        raise MatapInputError(f"model: agents must be one of {', '.join(AGENT_CHOICES)}, "
                              f"got {kw['agents']!r}")
    return ModelConfig(**kw)


class MixedAttention(nn.Module):
    """Mixed attention with per-head edge terms (module docstring); one per layer."""

    def __init__(self, dim: int, heads: int, edge_dim: int, mode: str):
        super().__init__()
        if dim % heads:
            raise ValueError("dim must be a multiple of heads")
        if mode not in ("naive", "regrouped"):
            raise ValueError(f"attention mode must be naive or regrouped, got {mode!r}")
        self.h, self.d, self.e, self.mode = heads, dim // heads, edge_dim, mode
        self.wx = nn.Linear(dim, dim)
        self.wy = nn.Linear(dim, dim)
        self.wv = nn.Linear(dim, dim)
        self.wo = nn.Linear(dim, dim)
        bound = 1.0 / math.sqrt(edge_dim)
        self.wz1 = nn.Parameter(torch.empty(heads, self.d, edge_dim).uniform_(-bound, bound))
        self.wz2 = nn.Parameter(torch.empty(heads, self.d, edge_dim).uniform_(-bound, bound))

    def project(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(source, target, value) projections of x (B, N, D), each (B, H, N, d)."""
        B, N, _ = x.shape

        def heads(t: torch.Tensor) -> torch.Tensor:
            return t.view(B, N, self.h, self.d).transpose(1, 2)

        return heads(self.wx(x)), heads(self.wy(x)), heads(self.wv(x))

    def edge_bias(self, z: torch.Tensor) -> torch.Tensor:
        """(B, H, N, M) the edge-edge term z_nm^T (Wz1_h^T Wz2_h) z_nm (no node state in it, so
        it can be cached for static edges)."""
        g = torch.einsum("hde,hdf->hef", self.wz1, self.wz2)  # (H, e, e)
        B, N, M, e = z.shape
        zg = (z.reshape(-1, e) @ g.permute(1, 0, 2).reshape(e, -1)).view(B, N, M, self.h, e)
        return (zg * z[:, :, :, None, :]).sum(-1).permute(0, 3, 1, 2)

    def scores(self, a0: torch.Tensor, c0: torch.Tensor, z: torch.Tensor | None,
               bias: torch.Tensor | None = None, zt: torch.Tensor | None = None) -> torch.Tensor:
        """(B, H, N, M) raw scores <a_nm, c_nm> from a0 (B,H,N,d), c0 (B,H,M,d), z (B,N,M,e);
        ``bias``: a precomputed :meth:`edge_bias` (regrouped mode only); ``zt``: z transposed
        to (B, M, N, e) and contiguous, when the caller has it (the same values, no copy)."""
        s = a0 @ c0.transpose(-1, -2)
        if z is None:
            return s
        if self.mode == "naive":
            a = a0[:, :, :, None, :] + torch.einsum("bnme,hde->bhnmd", z, self.wz1)
            c = c0[:, :, None, :, :] + torch.einsum("bnme,hde->bhnmd", z, self.wz2)
            return (a * c).sum(-1)
        # <a0_n, Wz2 z_nm>: batch over (b, n): (H, e) @ (e, M)
        p = torch.einsum("bhnd,hde->bnhe", a0, self.wz2)
        s = s.add_((p @ z.transpose(2, 3)).transpose(1, 2))  # in place: s is a fresh product
        # <Wz1 z_nm, c0_m>: batch over (b, m): (N, e) @ (e, H)
        q = torch.einsum("bhmd,hde->bmeh", c0, self.wz1)
        s = s.add_(((z.transpose(1, 2) if zt is None else zt) @ q).permute(0, 3, 2, 1))
        return s.add_(self.edge_bias(z) if bias is None else bias)

    def attend(self, src: tuple[torch.Tensor, torch.Tensor, torch.Tensor],
               tgt: tuple[torch.Tensor, torch.Tensor, torch.Tensor],
               z: torch.Tensor | None, src_mask: torch.Tensor | None,
               bias: torch.Tensor | None = None, zt: torch.Tensor | None = None) -> torch.Tensor:
        """Attention from the source projections to the targets; (B, M, D) before ``wo``.
        ``src_mask`` None: every source is real (the mask would change nothing); ``zt``: see
        :meth:`scores`."""
        a0, _, v = src
        _, c0, _ = tgt
        s = self.scores(a0, c0, z, bias, zt)
        if torch.is_grad_enabled() and s.requires_grad:
            s = 10.0 * torch.tanh(s / math.sqrt(self.d))
            if src_mask is not None:
                s = s.masked_fill(~src_mask[:, None, :, None], NEG)
        else:  # inference: the same operations in place (bit for bit the same values)
            s = s.div_(math.sqrt(self.d)).tanh_().mul_(10.0)
            if src_mask is not None:
                s = s.masked_fill_(~src_mask[:, None, :, None], NEG)
        alpha = torch.softmax(s, dim=2)
        out = torch.einsum("bhnm,bhnd->bhmd", alpha, v)
        B, H, M, d = out.shape
        return out.transpose(1, 2).reshape(B, M, H * d)


class Layer(nn.Module):
    """One backbone layer over (tasks, agents), see the module docstring."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.att = MixedAttention(cfg.dim, cfg.heads, cfg.edge_dim, cfg.attention)
        self.ff = nn.Sequential(nn.Linear(cfg.dim, cfg.ff), nn.ReLU(), nn.Linear(cfg.ff, cfg.dim))
        self.alpha1 = nn.Parameter(torch.zeros(()))
        self.alpha2 = nn.Parameter(torch.zeros(()))

    def forward(self, ht: torch.Tensor, ha: torch.Tensor, z_tt: torch.Tensor, z_at: torch.Tensor,
                tmask: torch.Tensor | None, amask: torch.Tensor | None,
                tt_bias: torch.Tensor | None = None,
                zt: tuple[torch.Tensor, torch.Tensor] | None = None
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """One layer; a mask None means every node of that type is real. ``zt``: the task-task
        and agent-task edges transposed ((B, T, T, e), (B, T, A, e), contiguous), shared by
        the layers of a pass (inference; the same values as transposing here)."""
        att = self.att
        pt, pa = att.project(ht), att.project(ha)
        at_bias = att.edge_bias(z_at) if att.mode == "regrouped" else None  # once for both
        zt = (None, None) if zt is None else zt
        z_ta = z_at.transpose(1, 2) if zt[1] is None else zt[1]
        dt = att.wo(att.attend(pt, pt, z_tt, tmask, tt_bias, zt[0])
                    + att.attend(pa, pt, z_at, amask, at_bias, zt[1]))
        da = att.wo(att.attend(pa, pa, None, amask)
                    + att.attend(pt, pa, z_ta, tmask,
                                 None if at_bias is None else at_bias.transpose(2, 3),
                                 None if zt[1] is None else z_at))
        ht = ht + self.alpha1 * dt
        ha = ha + self.alpha1 * da
        ht = ht + self.alpha2 * self.ff(ht)
        ha = ha + self.alpha2 * self.ff(ha)
        return ht, ha


class PolicyNet(nn.Module):
    """Encoder, backbone and two-stage decoder (module docstring)."""

    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        nf = n_features(cfg.n_skills, cfg.features)
        D, e, h = cfg.dim, cfg.edge_dim, max(cfg.dim // 2, 8)
        self.task_in = nn.Linear(nf["task"], h)
        self.agent_in = nn.Linear(nf["agent"], h)
        self.node_shared = nn.Linear(h, D)
        self.rand_id = nn.Linear(1, D)
        self.tt_in = nn.Sequential(nn.Linear(nf["tt"], e), nn.ReLU(), nn.Linear(e, e), nn.ReLU())
        self.at_in = nn.Sequential(nn.Linear(nf["at"], e), nn.ReLU(), nn.Linear(e, e), nn.ReLU())
        self.layers = nn.ModuleList([Layer(cfg) for _ in range(cfg.layers)])
        self.task_head = nn.Sequential(nn.Linear(D + nf["task"], D), nn.ReLU(), nn.Linear(D, 1))
        self.agent_head = nn.Sequential(
            nn.Linear(2 * D + nf["agent"] + nf["at"], D), nn.ReLU(), nn.Linear(D, 1))

    # ------------------------------------------------------------------ backbone
    def backbone(self, task_x: torch.Tensor, agent_x: torch.Tensor, at_x: torch.Tensor,
                 tt_x: torch.Tensor | None, tmask: torch.Tensor, amask: torch.Tensor,
                 generator: torch.Generator | None = None,
                 tt_cached: tuple[torch.Tensor, list] | None = None,
                 ids: tuple[torch.Tensor, torch.Tensor] | None = None
                 ) -> tuple[torch.Tensor, torch.Tensor]:
        """Final task (B, T, D) and agent (B, A, D) embeddings of the graph. ``tt_cached``:
        the task-task edge embeddings and per-layer edge biases already computed (then
        ``tt_x`` is unused). ``ids``: the random node ids in (0, 1) of the tasks (B, T) and
        agents (B, A) (inference: per row, independent of the batch, :mod:`.rng`); None:
        drawn from ``generator`` (training)."""
        ht = self.node_shared(torch.relu(self.task_in(task_x)))
        ha = self.node_shared(torch.relu(self.agent_in(agent_x)))
        if self.cfg.random_ids:
            B, T, _ = ht.shape
            if ids is None:
                u = torch.rand(B, T + ha.shape[1], 1, generator=generator, device=ht.device)
            else:
                u = torch.cat([ids[0], ids[1]], dim=1)[:, :, None]
            rid = self.rand_id(u.to(ht.dtype))
            ht = ht + rid[:, :T]
            ha = ha + rid[:, T:]
        if tt_cached is None:
            z_tt, biases = self.tt_in(tt_x), [None] * len(self.layers)
        else:
            z_tt, biases = tt_cached
        z_at = self.at_in(at_x)
        # a mask with every source real changes nothing: skip it (None)
        tm = None if bool(tmask.all()) else tmask
        am = None if bool(amask.all()) else amask
        zt = None
        if self.cfg.attention == "regrouped" and not torch.is_grad_enabled():
            # the transposed edges, made contiguous once per pass for every layer
            zt = (z_tt.transpose(1, 2).contiguous(), z_at.transpose(1, 2).contiguous())
        for layer, bias in zip(self.layers, biases, strict=True):
            ht, ha = layer(ht, ha, z_tt, z_at, tm, am, bias, zt)
        return ht, ha

    def tt_cache(self, tt_static: torch.Tensor) -> tuple[torch.Tensor, list]:
        """Edge embeddings (n, T, T, e) and per-layer edge biases (n, H, T, T) of the static
        task-task features (regrouped attention; naive: biases None)."""
        z = self.tt_in(tt_static)
        if self.cfg.attention != "regrouped":
            return z, [None] * len(self.layers)
        return z, [layer.att.edge_bias(z).contiguous() for layer in self.layers]

    def encode(self, obs, tt_static: torch.Tensor, inst_of: torch.Tensor,
               generator: torch.Generator | None = None,
               cache: tuple[torch.Tensor, list] | None = None,
               ids: tuple[torch.Tensor, torch.Tensor] | None = None
               ) -> tuple[torch.Tensor, torch.Tensor]:
        """Backbone over the remaining tasks only (compacted, then scattered back to (B, T, D)).
        ``cache``: :meth:`tt_cache` of ``tt_static`` (inference: computed once per
        construction). ``ids``: random node ids of every task (B, T) and agent (B, A) in the
        instance's own indexing (see :meth:`backbone`)."""
        tm = obs.task_mask
        B, T = tm.shape
        n = int(tm.sum(1).max()) if B else 0
        n = max(n, 1)
        idx = torch.argsort((~tm).to(torch.int8), dim=1, stable=True)[:, :n]  # remaining first
        keep = torch.gather(tm, 1, idx)
        keep = keep | (~keep.any(1, keepdim=True) & (torch.arange(n, device=tm.device) == 0))
        g = idx[:, :, None].expand(-1, -1, obs.task_x.shape[2])
        tx = torch.gather(obs.task_x, 1, g)
        atx = torch.gather(obs.at_x, 2, idx[:, None, :, None].expand(
            -1, obs.at_x.shape[1], -1, obs.at_x.shape[3]))
        if cache is None:
            i0, i1, i2 = inst_of[:, None, None], idx[:, :, None], idx[:, None, :]
            ttx, tc = tt_static[i0, i1, i2], None
        else:
            # gathers through one linear index (index_select): ~3x faster than advanced
            # indexing with broadcast index tensors on the (instances, T, T) caches
            z, biases = cache
            ttx = None
            Ti = z.shape[1]
            lin = (inst_of[:, None, None] * Ti + idx[:, :, None]) * Ti + idx[:, None, :]
            zc = z.reshape(-1, z.shape[3]).index_select(0, lin.view(-1)).view(B, n, n, -1)
            H = self.cfg.heads
            hh = torch.arange(H, device=idx.device)[None, :, None, None]
            lb = ((inst_of[:, None, None, None] * H + hh) * Ti + idx[:, None, :, None]) * Ti \
                + idx[:, None, None, :]
            lb = lb.view(-1)
            tc = (zc, [None if b is None else b.reshape(-1).index_select(0, lb).view(B, H, n, n)
                       for b in biases])
        if ids is not None:
            ids = (torch.gather(ids[0], 1, idx), ids[1])
        ht_c, ha = self.backbone(tx, obs.agent_x, atx, ttx, keep, obs.agent_mask, generator, tc,
                                 ids)
        ht = ht_c.new_zeros(B, T, ht_c.shape[2])
        ht = ht.scatter(1, idx[:, :, None].expand(-1, -1, ht_c.shape[2]), ht_c)
        return ht, ha

    # ------------------------------------------------------------------ decoder
    def task_logits(self, ht: torch.Tensor, obs) -> torch.Tensor:
        """(B, T) logits of the tasks, ``MASKED`` outside ``obs.valid``."""
        lg = self.task_head(torch.cat([ht, obs.task_x], dim=2)).squeeze(2)
        return lg.masked_fill(~obs.valid, MASKED)

    def agent_logits(self, ha: torch.Tensor, ht: torch.Tensor, obs,
                     t: torch.Tensor) -> torch.Tensor:
        """(B, A) agent logits conditioned on the chosen tasks ``t`` (B,) (unmasked)."""
        B, A, _ = ha.shape
        rows = torch.arange(B, device=ha.device)
        hsel = ht[rows, t][:, None, :].expand(-1, A, -1)
        at = obs.at_column(t) if hasattr(obs, "at_column") else obs.at_x[rows, :, t]  # (B,A,Fat)
        return self.agent_head(torch.cat([ha, hsel, obs.agent_x, at], dim=2)).squeeze(2)


def masked_log_softmax(logits: torch.Tensor, mask: torch.Tensor, dim: int = -1) -> torch.Tensor:
    """log-softmax over the entries of ``mask`` (``MASKED`` elsewhere, finite gradients)."""
    lg = logits.masked_fill(~mask, MASKED)
    out = torch.log_softmax(lg, dim=dim)
    return out.masked_fill(~mask, MASKED)


def agent_log_probs(agent_logits: torch.Tensor, choice_mask: torch.Tensor) -> torch.Tensor:
    """(B, S, A) per-skill log-probabilities from (B, A) logits and the (B, S, A) env mask."""
    lg = agent_logits[:, None, :].expand_as(choice_mask)
    return masked_log_softmax(lg, choice_mask, dim=2)


def n_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
