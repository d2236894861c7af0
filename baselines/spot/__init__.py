"""SPOT, the paper's reference model (extra ``[spot]``: torch, timm, accelerate, diffusers, safetensors).

One file per concern, as LeRobot lays out a policy:

- ``configuration``: ``SpotConfig`` (architecture, every ablation a value), ``TrainConfig``, presets (no torch);
- ``backbone``: the timm backbone, weights from a local file only;
- ``modeling``: ``SpotPolicy`` (task encoder, observation encoder, trajectory generator, flow/diffusion heads);
- ``features``: the on-disk cache of frozen backbone tokens;
- ``data``: training samples rendered by the harness's own batch builder, per-sample noise, batch sampler;
- ``checkpoint``: run folders, checkpoints (safetensors) and loading;
- ``training``: ``train()`` with accelerate (CPU, one GPU or several), validation, exact resume;
- ``predictor``: ``SpotPredictor``, the harness's ``Predictor`` (registered as ``spot``).
"""
