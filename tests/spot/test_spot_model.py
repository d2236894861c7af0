"""SPOT's configuration and model: presets, shapes per variant, built modules, heads, determinism, overfitting."""

from __future__ import annotations

import math

import numpy as np
import pytest

for _m in ("torch", "timm", "accelerate", "diffusers", "safetensors"):
    pytest.importorskip(_m, reason=f"SPOT tests need the [spot] extra ({_m} is missing): pip install -e '.[spot]'")

import torch  # noqa: E402
from spvtp_baselines.spot.configuration import FLOW_BETA, PRESETS, SpotConfig, preset  # noqa: E402
from spvtp_baselines.spot.data import initial_noise, training_draws  # noqa: E402
from spvtp_baselines.spot.modeling import SpotPolicy, sinusoidal_time  # noqa: E402

from spvtp_bench.errors import ConfigError  # noqa: E402
from spvtp_bench.harness.prompts import VARIANTS  # noqa: E402
from tests.spot.factory import tiny_config  # noqa: E402

B, S = 5, 32


def make_inputs(variant: str, B: int = B, K: int = 4, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    kind = VARIANTS[variant][4]
    width = {"box": 4, "point": 2, "none": 0}[kind]
    lo = torch.rand(B, 2, generator=g) * 0.5
    box = torch.cat([lo, lo + 0.3], dim=1)
    coords = box if width == 4 else ((box[:, :2] + box[:, 2:]) / 2 if width == 2 else box[:, :0])
    _, _, obj, tgt, _ = VARIANTS[variant]
    mask = torch.tensor([[obj, tgt]] * B) if width else torch.zeros(B, 2, dtype=torch.bool)
    return {
        "first_frame": torch.randint(0, 256, (B, S, S, 3), generator=g, dtype=torch.uint8),
        "current_frame": torch.randint(0, 256, (B, S, S, 3), generator=g, dtype=torch.uint8),
        "history": torch.randn(B, K, 10, generator=g) * 0.01,
        "prompt_object": coords.clone() * mask[:, :1], "prompt_target": coords.flip(0).clone() * mask[:, 1:],
        "prompt_mask": mask,
        "future": torch.randn(B, 16, 10, generator=g) * 0.05, "noise": torch.randn(B, 16, 10, generator=g),
        "time": torch.rand(B, generator=g) * 0.999 + 0.001, "timestep": torch.randint(0, 20, (B,), generator=g),
    }


def build(cfg: SpotConfig, seed: int = 0) -> SpotPolicy:
    torch.manual_seed(seed)
    return SpotPolicy(cfg)


# --- configuration -------------------------------------------------------------------------------------


def test_paper_preset_is_the_appendix() -> None:
    m, t = preset("paper")
    assert (m.backbone, m.backbone_image_size, m.freeze_backbone, m.dim) == ("vit_base_patch14_dinov2", 224, True, 768)
    assert (m.fusion_layers, m.fusion_heads, m.decoder_layers, m.decoder_heads) == (4, 12, 6, 12)
    assert (m.history, m.horizon, m.head, m.flow_steps, m.variant) == (4, 16, "flow", 10, "vision_bbox_and_bbox")
    assert (t.lr, t.global_batch, t.epochs, t.val_every, t.num_workers, t.grad_clip) == (2e-4, 128, 30, 2, 4, 1.0)


def test_cpu_preset_shrinks_and_overrides_apply() -> None:
    m, t = preset("cpu", "none", {"head": "diffusion", "history": 0, "global_batch": 32})
    assert m.dim < 768 and m.backbone_image_size < 224 and m.variant == "none"
    assert (m.head, m.history, t.global_batch) == ("diffusion", 0, 32)
    assert set(PRESETS) == {"paper", "cpu", "cpu-pretrained", "cpu-finetune", "tiny"}
    pre, _ = preset("cpu-pretrained")
    fine, ft = preset("cpu-finetune")
    assert (pre.backbone, pre.freeze_backbone, pre.backbone_stage) == ("tf_efficientnet_lite0", True, 3)
    assert (fine.backbone, fine.freeze_backbone, fine.backbone_frozen_blocks) == ("tf_efficientnet_lite0", False, 8)


@pytest.mark.parametrize("bad, msg", [({"head": "gan"}, "unknown head"), ({"dims": 3}, "did you mean 'dim'"),
                                      ({"dim": 30}, "not divisible")], ids=["head", "typo", "heads"])
def test_bad_settings_are_one_line_errors(bad: dict, msg: str) -> None:
    with pytest.raises(ConfigError, match=msg):
        preset("paper", None, bad)


# --- shapes and modules --------------------------------------------------------------------------------


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_shapes_and_every_parameter_trains(variant: str) -> None:
    """Z_cond has 1 + M task tokens, N + 1 current-frame tokens and K history tokens; no parameter is unused."""
    model = build(tiny_config(variant=variant))
    inputs = make_inputs(variant)
    cond, valid = model.encode(inputs)
    M = {"box": 4, "point": 2, "none": 2}[VARIANTS[variant][4]]
    if variant in ("object_only", "target_only"):
        M = 2
    assert cond.shape == (B, 1 + M + model.n_backbone_tokens + 4, 32)
    assert valid.all()
    loss = model(inputs)
    loss.backward()
    unused = [n for n, p in model.named_parameters() if p.requires_grad and (p.grad is None or not p.grad.abs().sum())]
    assert unused == []
    assert model.predict(inputs, torch.randn(B, 16, 10)).shape == (B, 16, 10)


def test_only_the_modules_a_variant_uses_exist() -> None:
    names = {v: {n.split(".")[1] for n, _ in build(tiny_config(variant=v)).named_parameters() if n.startswith("task.")}
             for v in ("none", "bbox", "point", "target_only")}
    assert "null_tokens" in names["none"] and "prompt_encoder" not in names["none"]
    assert {"prompt_encoder", "role_embed", "corner_embed"} <= names["bbox"] and "null_tokens" not in names["bbox"]
    assert "corner_embed" not in names["point"]
    assert build(tiny_config(variant="target_only")).task.role_embed.shape[0] == 1
    no_hist = build(tiny_config(history=0))
    assert not any(n.startswith("history") for n, _ in no_hist.named_parameters())
    assert not any(p.requires_grad for p in build(tiny_config()).backbone.parameters())
    assert any(p.requires_grad for p in build(tiny_config(freeze_backbone=False)).backbone.parameters())


def test_frozen_backbone_stays_in_eval_mode() -> None:
    model = build(tiny_config())
    model.train()
    assert not model.backbone.model.training and model.generator.training


def test_an_absent_role_contributes_nothing() -> None:
    """missing-object: the object's coordinates, whatever they are, do not change the prediction."""
    model = build(tiny_config(variant="bbox")).eval()
    a = make_inputs("bbox")
    a["prompt_mask"][:, 0] = False
    b = {k: v.clone() for k, v in a.items()}
    b["prompt_object"] = torch.rand_like(b["prompt_object"])
    noise = torch.randn(B, 16, 10)
    torch.testing.assert_close(model.predict(a, noise), model.predict(b, noise), atol=1e-6, rtol=0)
    c = {k: v.clone() for k, v in a.items()}
    c["prompt_target"] = torch.rand_like(c["prompt_target"])  # the present role does matter
    assert (model.predict(c, noise) - model.predict(a, noise)).abs().max() > 1e-4


def test_history_uses_the_last_k_steps() -> None:
    model = build(tiny_config(history=2)).eval()
    a = make_inputs("bbox", K=4)
    b = {k: v.clone() for k, v in a.items()}
    b["history"][:, :2] = 5.0  # older than K = 2: ignored
    noise = torch.randn(B, 16, 10)
    torch.testing.assert_close(model.predict(a, noise), model.predict(b, noise), atol=1e-6, rtol=0)


# --- heads ---------------------------------------------------------------------------------------------


def test_flow_training_target_and_interpolation() -> None:
    """x_t = (1 - t) x0 + t eps reaches the generator; the loss is the MSE to eps - x0 (normalised actions)."""
    model = build(tiny_config())
    model.set_normalization(np.full(10, 0.01), np.full(10, 0.02))
    inputs = make_inputs("vision_bbox_and_bbox")
    seen = {}

    def fake(x, t, cond, valid):  # noqa: ANN001, ANN202
        seen["x"], seen["t"] = x.clone(), t.clone()
        return torch.zeros_like(x)

    model.generator.forward = fake  # type: ignore[method-assign]
    loss = model.loss(inputs)
    x0 = (inputs["future"] - 0.01) / 0.02
    t = inputs["time"][:, None, None]
    torch.testing.assert_close(seen["x"], (1 - t) * x0 + t * inputs["noise"])
    torch.testing.assert_close(seen["t"], inputs["time"])
    torch.testing.assert_close(loss, ((inputs["noise"] - x0) ** 2).mean())


def test_flow_sampling_is_ten_euler_steps_from_one_to_zero() -> None:
    model = build(tiny_config())
    model.set_normalization(np.zeros(10), np.full(10, 2.0))
    times = []
    velocity = torch.randn(1, 16, 10)

    def fake(x, t, cond, valid):  # noqa: ANN001, ANN202
        times.append(float(t[0]))
        return velocity.expand_as(x)

    model.generator.forward = fake  # type: ignore[method-assign]
    z = torch.randn(3, 16, 10)
    cond, valid = model.encode(make_inputs("vision_bbox_and_bbox", B=3))
    out = model.sample(cond, valid, z)
    np.testing.assert_allclose(times, [1.0 - i / 10 for i in range(10)], atol=1e-7)
    torch.testing.assert_close(out, (z - velocity) * 2.0)  # x_0 = x_1 - integral of v, then denormalised


def test_diffusion_target_and_ddim_sampling() -> None:
    from diffusers import DDPMScheduler

    for prediction in ("epsilon", "sample"):
        model = build(tiny_config(head="diffusion", diffusion_prediction=prediction))
        inputs = make_inputs("bbox")
        seen = {}

        def fake(x, t, cond, valid, seen=seen):  # noqa: ANN001, ANN202
            seen["x"], seen["t"] = x.clone(), t.clone()
            return torch.zeros_like(x)

        model.generator.forward = fake  # type: ignore[method-assign]
        loss = model.loss(inputs)
        ref = DDPMScheduler(num_train_timesteps=20, beta_schedule="squaredcos_cap_v2", clip_sample=False)
        abar = ref.alphas_cumprod[inputs["timestep"]][:, None, None]
        x0 = inputs["future"]
        torch.testing.assert_close(seen["x"], abar.sqrt() * x0 + (1 - abar).sqrt() * inputs["noise"])
        torch.testing.assert_close(seen["t"], inputs["timestep"].float() / 20)
        target = inputs["noise"] if prediction == "epsilon" else x0
        torch.testing.assert_close(loss, (target**2).mean())
    model = build(tiny_config(head="diffusion")).eval()
    z = torch.randn(2, 16, 10)
    cond, valid = model.encode(make_inputs("bbox", B=2))
    assert torch.isfinite(model.sample(cond, valid, z)).all()


def _reference_ddim(model: SpotPolicy, fake, z: torch.Tensor, prediction: str) -> torch.Tensor:  # noqa: ANN001
    """DDIM (eta = 0) written out from the papers: the cosine schedule of Nichol & Dhariwal (betas capped at 0.999),
    "leading" timesteps T // n apart, x_0 and eps from the model output, then the deterministic update."""
    T, n = model.cfg.diffusion_train_steps, model.cfg.diffusion_inference_steps

    def alpha_bar(t: float) -> float:
        return math.cos((t + 0.008) / 1.008 * math.pi / 2) ** 2

    betas = [min(1 - alpha_bar((i + 1) / T) / alpha_bar(i / T), 0.999) for i in range(T)]
    abar = np.cumprod([1 - b for b in betas])
    ratio = T // n
    x = z.double()
    for k in [i * ratio for i in range(n)][::-1]:
        a_t = abar[k]
        a_prev = abar[k - ratio] if k - ratio >= 0 else 1.0
        out = fake(x.float(), torch.full((z.shape[0],), k / T), None, None).double()
        if prediction == "epsilon":
            eps, x0 = out, (x - math.sqrt(1 - a_t) * out) / math.sqrt(a_t)
        else:
            x0, eps = out, (x - math.sqrt(a_t) * out) / math.sqrt(1 - a_t)
        x = math.sqrt(a_prev) * x0 + math.sqrt(1 - a_prev) * eps
    return model.denormalize(x.float())


@pytest.mark.parametrize("prediction", ["epsilon", "sample"])
def test_ddim_sampling_equals_a_reference_loop(prediction: str) -> None:
    """DDIM must sample with the schedule and prediction type the DDPM trained with (a scheduler built with another
    beta schedule, or without the prediction type, fails here)."""
    model = build(tiny_config(head="diffusion", diffusion_prediction=prediction)).eval()
    model.set_normalization(np.full(10, 0.1), np.full(10, 2.0))

    def fake(x, t, cond, valid):  # noqa: ANN001, ANN202 - a smooth stand-in for the trained generator
        return 0.5 * x + 0.2 * t[:, None, None]

    model.generator.forward = fake  # type: ignore[method-assign]
    z = torch.randn(3, 16, 10, generator=torch.Generator().manual_seed(1))
    got = model.sample(torch.zeros(3, 1, 32), torch.ones(3, 1, dtype=torch.bool), z)
    torch.testing.assert_close(got, _reference_ddim(model, fake, z, prediction), rtol=1e-4, atol=1e-4)


def test_sinusoidal_time_reference() -> None:
    t = torch.tensor([0.0, 0.3, 1.0])
    got = sinusoidal_time(t, 8).numpy()
    periods = 0.004 * (4.0 / 0.004) ** np.linspace(0, 1, 4)
    arg = t.numpy()[:, None] * 2 * math.pi / periods[None]
    np.testing.assert_allclose(got, np.concatenate([np.sin(arg), np.cos(arg)], 1), atol=3e-4)  # float32 phases up to 1571 rad


def test_training_draws_are_per_sample_and_beta_distributed() -> None:
    cfg = tiny_config()
    a, b = training_draws(cfg, 0, 3, 17), training_draws(cfg, 0, 3, 17)
    assert np.array_equal(a["noise"], b["noise"]) and a["time"] == b["time"]
    assert not np.array_equal(a["noise"], training_draws(cfg, 0, 4, 17)["noise"])
    t = np.array([training_draws(cfg, 1, 0, i)["time"] for i in range(3000)])
    assert t.min() >= 0.001 and t.max() <= 1.0
    mean = FLOW_BETA[0] / sum(FLOW_BETA) * 0.999 + 0.001
    assert abs(t.mean() - mean) < 0.02


def test_initial_noise_depends_on_sample_and_seed_only() -> None:
    ids = ["a/b/c@4", "a/b/c@5", "x/y/z@9"]
    full = initial_noise(ids, 3, 16)
    torch.testing.assert_close(initial_noise(ids[::-1], 3, 16), full.flip(0))
    torch.testing.assert_close(initial_noise(ids[1:2], 3, 16)[0], full[1])
    assert not torch.equal(initial_noise(ids, 4, 16), full)


@pytest.mark.parametrize("head", ["flow", "diffusion"])
def test_sampling_is_per_sample_whatever_the_batch(head: str) -> None:
    model = build(tiny_config(head=head)).eval()
    inputs = {k: v for k, v in make_inputs("vision_bbox_and_bbox", B=6).items()}
    ids = [f"s/t/e@{i}" for i in range(6)]
    full = model.predict(inputs, initial_noise(ids, 0, 16))
    perm = [3, 0, 5, 1, 4, 2]
    permuted = model.predict({k: v[perm] for k, v in inputs.items()}, initial_noise([ids[i] for i in perm], 0, 16))
    torch.testing.assert_close(permuted, full[perm], atol=1e-5, rtol=0)
    one = model.predict({k: v[2:3] for k, v in inputs.items()}, initial_noise(ids[2:3], 0, 16))
    torch.testing.assert_close(one[0], full[2], atol=1e-5, rtol=0)


def test_a_tiny_model_overfits_a_handful_of_samples() -> None:
    """Four samples with smooth (constant-velocity) chunks: the loss falls ~8x and sampled chunks land close."""
    torch.manual_seed(0)
    model = build(tiny_config(dim=64, decoder_heads=4, fusion_heads=4))
    data = make_inputs("vision_bbox_and_bbox", B=4, seed=3)
    velocity = torch.randn(4, 1, 10, generator=torch.Generator().manual_seed(5)) * 0.01
    data["future"] = futures = velocity * torch.arange(1, 17).float()[None, :, None]
    model.set_normalization(futures.reshape(-1, 10).mean(0), futures.reshape(-1, 10).std(0))
    g = torch.Generator().manual_seed(1)
    spread = (futures - futures.mean(0)).norm(dim=-1).mean()

    def error() -> float:
        model.eval()
        pred = model.predict(data, torch.randn(4, 16, 10, generator=g))
        model.train()
        return float((pred - futures).norm(dim=-1).mean() / spread)

    before = error()
    opt = torch.optim.AdamW(model.trainable_parameters(), lr=3e-3)
    losses = []
    for _ in range(200):
        batch = {**data, "noise": torch.randn(4, 16, 10, generator=g),
                 "time": torch.distributions.Beta(1.5, 1.0).sample((4,)) * 0.999 + 0.001}
        loss = model(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert np.mean(losses[-20:]) < 0.25 * np.mean(losses[:10])
    after = error()
    assert after < 0.5 and after < 0.5 * before
