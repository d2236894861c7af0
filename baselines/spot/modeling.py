"""SPOT (Section 4): task encoder, observation encoder and trajectory generator with a flow or diffusion head.

Shapes (B samples, S harness frame side, N + 1 backbone tokens of width C, D policy width, H = 16)::

    first frame (B, S, S, 3) ─ backbone ─ proj + type[0] ─► F_0 (B, N+1, D) ─┐
    prompts (B, 4|2|0) x 2 ─ Fourier + MLP + role/corner ─► Z_prompt (B, M, D) ─ cross-attn decoder ─► Z_fused
                                                  Z_task = [F_0[:, 0]; Z_fused]               (B, M+1, D)
    current frame ─ same backbone ─ same proj + type[1] ─► F_t                                (B, N+1, D)
    history (B, K, 10) ─ Linear-GELU-Linear + temporal pos + history type ─► Z_hist           (B, K, D)
    Z_cond = [Z_task; F_t; Z_hist]                                                            (B, M+N+K+2, D)
    x (B, H, 10) ─ Linear + waypoint pos + time MLP ─ 6-layer decoder (memory Z_cond) ─► (B, H, 10)

Only the modules a variant uses exist: ``none`` has two learned null tokens and no prompt MLP; box variants have
corner embeddings, point variants none; each role embedding exists only if the variant keeps that role; with
K = 0 there is no history encoder. An absent role (``missing-*`` conditions, a variant without that role)
contributes no token: its tokens are masked out of the fusion self-attention and out of Z_cond.

The condition is encoded once per sample (``encode``) and reused by every integration step (``sample``).
"""

from __future__ import annotations

import math
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from .backbone import Backbone
from .configuration import ACTION_DIM, TIME_MAX_PERIOD, TIME_MIN_PERIOD, SpotConfig

Inputs = dict[str, torch.Tensor]


def _param(*shape: int) -> nn.Parameter:
    return nn.Parameter(torch.randn(*shape) * 0.02)


def _decoder(dim: int, heads: int, layers: int, ffn_mult: int, dropout: float) -> nn.TransformerDecoder:
    layer = nn.TransformerDecoderLayer(dim, heads, ffn_mult * dim, dropout=dropout, activation="gelu",
                                       batch_first=True, norm_first=True)
    return nn.TransformerDecoder(layer, layers, norm=nn.LayerNorm(dim))


def sinusoidal_time(t: torch.Tensor, dim: int) -> torch.Tensor:
    """(B,) times -> (B, dim) sin/cos features over periods from 0.004 to 4.0 (log-spaced)."""
    fraction = torch.linspace(0.0, 1.0, dim // 2, dtype=torch.float32, device=t.device)
    period = TIME_MIN_PERIOD * (TIME_MAX_PERIOD / TIME_MIN_PERIOD) ** fraction
    arg = t.float()[:, None] * (2 * math.pi / period)[None, :]
    return torch.cat([torch.sin(arg), torch.cos(arg)], dim=-1)


class FourierPromptEncoder(nn.Module):
    """(B, M, 2) normalised coordinates -> (B, M, D): ``[xy, sin(2^k pi xy), cos(2^k pi xy)]`` then an MLP."""

    def __init__(self, bands: int, dim: int) -> None:
        super().__init__()
        self.register_buffer("freqs", (2.0 ** torch.arange(bands, dtype=torch.float32)) * math.pi, persistent=False)
        self.mlp = nn.Sequential(nn.Linear(2 + 4 * bands, dim), nn.GELU(), nn.Linear(dim, dim))

    def forward(self, xy: torch.Tensor) -> torch.Tensor:
        arg = xy[..., None] * self.freqs  # (B, M, 2, L)
        feats = torch.cat([xy, torch.sin(arg).flatten(-2), torch.cos(arg).flatten(-2)], dim=-1)
        return self.mlp(feats)


def prompt_coordinates(cfg: SpotConfig, prompt: torch.Tensor) -> torch.Tensor:
    """One role's (B, 4|2|0) prompt as the model's (B, tokens_per_role, 2) coordinates.

    A batch of another coordinate kind than the model's is adapted (points become zero-size boxes, boxes their
    centres); a batch without coordinates gives zeros (the caller masks them out).
    """
    B = prompt.shape[0]
    kind = cfg.coordinate_kind
    if prompt.shape[1] == 0:
        return prompt.new_zeros(B, cfg.tokens_per_role, 2)
    if kind == "box":
        box = prompt if prompt.shape[1] == 4 else torch.cat([prompt, prompt], dim=1)
        return box.reshape(B, 2, 2)
    centre = (prompt[:, :2] + prompt[:, 2:]) / 2 if prompt.shape[1] == 4 else prompt
    return centre.reshape(B, 1, 2)


class TaskEncoder(nn.Module):
    """First-frame tokens + coordinate prompts -> Z_task (B, M + 1, D) and its validity mask (B, M + 1)."""

    def __init__(self, cfg: SpotConfig) -> None:
        super().__init__()
        self.cfg = cfg
        D = cfg.dim
        self.roles = [r for r, used in enumerate(cfg.coordinate_roles) if used]
        if cfg.coordinate_kind == "none":
            self.null_tokens = _param(2, D)
        else:
            self.prompt_encoder = FourierPromptEncoder(cfg.fourier_bands, D)
            self.role_embed = _param(len(self.roles), D)
            if cfg.coordinate_kind == "box":
                self.corner_embed = _param(2, D)
        self.fusion = _decoder(D, cfg.fusion_heads, cfg.fusion_layers, cfg.ffn_mult, cfg.dropout)

    def prompt_tokens(self, prompt_object: torch.Tensor, prompt_target: torch.Tensor,
                      prompt_mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, M, D) prompt tokens before fusion and their (B, M) presence."""
        B = prompt_mask.shape[0]
        if self.cfg.coordinate_kind == "none":
            return self.null_tokens[None].expand(B, -1, -1), torch.ones(B, 2, dtype=torch.bool, device=prompt_mask.device)
        tokens, valid = [], []
        for slot, role in enumerate(self.roles):
            xy = prompt_coordinates(self.cfg, (prompt_object, prompt_target)[role].float())
            tok = self.prompt_encoder(xy) + self.role_embed[slot]
            if self.cfg.coordinate_kind == "box":
                tok = tok + self.corner_embed
            present = prompt_mask[:, role].bool() if (prompt_object, prompt_target)[role].shape[1] else \
                torch.zeros(B, dtype=torch.bool, device=prompt_mask.device)
            tokens.append(tok)
            valid.append(present[:, None].expand(-1, tok.shape[1]))
        return torch.cat(tokens, dim=1), torch.cat(valid, dim=1)

    def forward(self, first: torch.Tensor, prompt_object: torch.Tensor, prompt_target: torch.Tensor,
                prompt_mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        queries, valid = self.prompt_tokens(prompt_object, prompt_target, prompt_mask)
        # A sample with no prompt token at all would attend to nothing; let its (dropped) tokens attend freely.
        pad = ~valid & valid.any(dim=1, keepdim=True)
        fused = self.fusion(queries, first, tgt_key_padding_mask=pad)
        ones = torch.ones(first.shape[0], 1, dtype=torch.bool, device=first.device)
        return torch.cat([first[:, :1], fused], dim=1), torch.cat([ones, valid], dim=1)


class TrajectoryDecoder(nn.Module):
    """Noisy chunk (B, H, 10), time (B,) and condition memory -> velocity / noise / sample (B, H, 10)."""

    def __init__(self, cfg: SpotConfig) -> None:
        super().__init__()
        D = cfg.dim
        self.in_proj = nn.Linear(ACTION_DIM, D)
        self.waypoint_pos = _param(cfg.horizon, D)
        self.time_mlp = nn.Sequential(nn.Linear(D, D), nn.SiLU(), nn.Linear(D, D))
        self.decoder = _decoder(D, cfg.decoder_heads, cfg.decoder_layers, cfg.ffn_mult, cfg.dropout)
        self.out = nn.Linear(D, ACTION_DIM)
        self.dim = D

    def forward(self, x: torch.Tensor, t: torch.Tensor, cond: torch.Tensor, cond_valid: torch.Tensor) -> torch.Tensor:
        time = self.time_mlp(sinusoidal_time(t, self.dim).to(x.dtype))
        h = self.in_proj(x) + self.waypoint_pos + time[:, None, :]
        h = self.decoder(h, cond, memory_key_padding_mask=~cond_valid)
        return self.out(h)


class SpotPolicy(nn.Module):
    """The SPOT policy: ``encode`` the condition once, ``loss`` for training, ``sample`` for inference.

    Inputs are dicts of tensors: ``first_frame``/``current_frame`` (B, S, S, 3) uint8 or precomputed
    ``first_tokens``/``current_tokens`` (B, N+1, C); ``history`` (B, K', 10) with K' >= K (the last K are used);
    ``prompt_object``/``prompt_target`` (B, 4|2|0); ``prompt_mask`` (B, 2) bool. Actions are normalised per
    dimension with ``action_mean``/``action_std`` (buffers, saved with the weights).
    """

    def __init__(self, cfg: SpotConfig, backbone_weights: str | None = None) -> None:
        super().__init__()
        self.cfg = cfg
        D = cfg.dim
        self.backbone = Backbone(cfg, backbone_weights)
        n_tokens, C = self.backbone.token_shape
        self.n_backbone_tokens = n_tokens
        self.backbone_dim = C
        self.proj = nn.Linear(C, D)
        self.image_type = _param(2, D)
        self.task = TaskEncoder(cfg)
        if cfg.history > 0:
            self.history_mlp = nn.Sequential(nn.Linear(ACTION_DIM, D), nn.GELU(), nn.Linear(D, D))
            self.history_pos = _param(cfg.history, D)
            self.history_type = _param(1, D)
        self.generator = TrajectoryDecoder(cfg)
        self.register_buffer("action_mean", torch.zeros(ACTION_DIM))
        self.register_buffer("action_std", torch.ones(ACTION_DIM))

    # --- normalisation -------------------------------------------------------------------------------
    def set_normalization(self, mean: Any, std: Any) -> None:
        """Per-dimension action statistics (std clamped at 1e-4)."""
        self.action_mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
        self.action_std.copy_(torch.as_tensor(std, dtype=torch.float32).clamp_min(1e-4))

    def normalize(self, a: torch.Tensor) -> torch.Tensor:
        return (a - self.action_mean) / self.action_std

    def denormalize(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.action_std + self.action_mean

    def trainable_parameters(self) -> list[nn.Parameter]:
        return [p for p in self.parameters() if p.requires_grad]

    # --- condition -----------------------------------------------------------------------------------
    def backbone_tokens(self, inputs: Inputs) -> tuple[torch.Tensor, torch.Tensor]:
        """(first, current) backbone tokens (B, N+1, C): precomputed ones, or one backbone call for both."""
        first, current = inputs.get("first_tokens"), inputs.get("current_tokens")
        frames = [inputs[k] for k, tok in (("first_frame", first), ("current_frame", current)) if tok is None]
        if frames:
            enc = self.backbone(torch.cat(frames, dim=0))
            parts = list(enc.split(frames[0].shape[0], dim=0))
            if first is None:
                first = parts.pop(0)
            if current is None:
                current = parts.pop(0)
        assert first is not None and current is not None
        dev = self.proj.weight.device
        return first.to(dev).float(), current.to(dev).float()

    def encode(self, inputs: Inputs) -> tuple[torch.Tensor, torch.Tensor]:
        """Z_cond (B, T, D) and its validity (B, T) bool."""
        first_raw, current_raw = self.backbone_tokens(inputs)
        first = self.proj(first_raw) + self.image_type[0]
        current = self.proj(current_raw) + self.image_type[1]
        dev = first.device
        po = inputs["prompt_object"].to(dev)
        pt = inputs["prompt_target"].to(dev)
        pm = inputs["prompt_mask"].to(dev)
        task, task_valid = self.task(first, po, pt, pm)
        parts, valid = [task, current], [task_valid, torch.ones(current.shape[:2], dtype=torch.bool, device=dev)]
        K = self.cfg.history
        if K > 0:
            hist = inputs["history"].to(dev).float()[:, -K:]
            if self.cfg.normalize_history:
                hist = self.normalize(hist)
            parts.append(self.history_mlp(hist) + self.history_pos + self.history_type)
            valid.append(torch.ones(hist.shape[:2], dtype=torch.bool, device=dev))
        return torch.cat(parts, dim=1), torch.cat(valid, dim=1)

    # --- training ------------------------------------------------------------------------------------
    def forward(self, inputs: Inputs) -> torch.Tensor:
        """The training loss (``loss``); ``forward`` so that DDP's gradient synchronisation wraps it."""
        return self.loss(inputs)

    def loss(self, inputs: Inputs) -> torch.Tensor:
        """Mean squared error of the head's target; needs ``future`` (B, H, 10), ``noise`` (B, H, 10) and
        ``time`` (B,) in (0, 1] (flow) or ``timestep`` (B,) integers (diffusion), drawn per sample by the data."""
        cond, valid = self.encode(inputs)
        x0 = self.normalize(inputs["future"].to(cond.device).float())
        eps = inputs["noise"].to(cond.device).float()
        if self.cfg.head == "flow":
            t = inputs["time"].to(cond.device).float()
            xt = (1 - t)[:, None, None] * x0 + t[:, None, None] * eps
            pred = self.generator(xt, t, cond, valid)
            return F.mse_loss(pred.float(), eps - x0)
        sched = self.ddpm()
        k = inputs["timestep"].to(cond.device).long()
        noisy = sched.add_noise(x0, eps, k)
        pred = self.generator(noisy, k.float() / self.cfg.diffusion_train_steps, cond, valid)
        target = eps if self.cfg.diffusion_prediction == "epsilon" else x0
        return F.mse_loss(pred.float(), target)

    # --- inference -----------------------------------------------------------------------------------
    def ddpm(self) -> Any:
        from diffusers import DDPMScheduler

        if not hasattr(self, "_ddpm"):
            self._ddpm = DDPMScheduler(**self.noise_schedule())
        return self._ddpm

    def noise_schedule(self) -> dict[str, Any]:
        """The one noise schedule of the diffusion head: DDPM trains with it, DDIM samples with the same."""
        return {"num_train_timesteps": self.cfg.diffusion_train_steps, "beta_schedule": "squaredcos_cap_v2",
                "prediction_type": self.cfg.diffusion_prediction, "clip_sample": False}

    @torch.no_grad()
    def sample(self, cond: torch.Tensor, valid: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """Integrate from the given initial noise (B, H, 10) to a denormalised action chunk (B, H, 10)."""
        x = noise.to(cond.device).float()
        B = x.shape[0]
        if self.cfg.head == "flow":
            n = self.cfg.flow_steps
            for i in range(n):  # forward Euler from t = 1 to t = 0
                t = torch.full((B,), 1.0 - i / n, device=x.device)
                x = x - self.generator(x, t, cond, valid).float() / n
        else:
            from diffusers import DDIMScheduler

            sched = DDIMScheduler(**self.noise_schedule())
            sched.set_timesteps(self.cfg.diffusion_inference_steps)
            for k in sched.timesteps:
                t = torch.full((B,), float(k) / self.cfg.diffusion_train_steps, device=x.device)
                out = self.generator(x, t, cond, valid).float()
                x = sched.step(out, int(k), x).prev_sample
        return self.denormalize(x)

    def predict(self, inputs: Inputs, noise: torch.Tensor) -> torch.Tensor:
        """(B, H, 10) action chunks from inputs and per-sample initial noise."""
        cond, valid = self.encode(inputs)
        return self.sample(cond, valid, noise)
