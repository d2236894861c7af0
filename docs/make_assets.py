"""Regenerate the README's leaderboard screenshot and figures (docs/*.png) from a synthetic-small demo folder.

Usage (after ``spvtp-bench demo --out /tmp/demo-small``; needs the ``[plots]`` extra and Debian's ``chromium``)::

    python docs/make_assets.py /tmp/demo-small

Runs prompt-retrieval under six prompt interventions and once more with ``weight=2.5``, turns the demo's
baselines and the committed reference models' predictions (SPOT with each encoder, LeRobot's ACT, from
``reference_results/synthetic-small/*/predictions/``) into leaderboard submissions, builds the leaderboard, takes a headless-Chromium screenshot of it,
draws every ``spvtp-bench plot`` kind, and writes palette PNGs (small files) into docs/.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

from click.testing import CliRunner
from PIL import Image

from spvtp_bench.cli import main as cli

DOCS = Path(__file__).resolve().parent
BASELINES = {"prompt-retrieval": ["history", "prompts"], "mean-chunk": [], "nearest-neighbour": ["history"],
             "zero-motion": ["history"], "constant-velocity": ["history"]}
CONDITIONS = "correct,shuffle-object,shuffle-target,swap,jitter-0.10,missing-object,missing-target"
SMALL = DOCS.parent / "reference_results" / "synthetic-small"
#: committed reference predictions shown as submissions: folder -> (predictions sub-folder, model, inputs, notes)
REFERENCE_MODELS = {
    "spot-vbb": ("spot/predictions/vision_bbox_and_bbox", "SPOT, BBox + visual (random-init ViT-S)",
                 ["first_frame", "current_frame", "history", "prompts"], "spvtp-bench spot reference, preset cpu"),
    "spot-none": ("spot/predictions/none", "SPOT, no prompt (random-init ViT-S)",
                  ["first_frame", "current_frame", "history"], "spvtp-bench spot reference, preset cpu"),
    "spot-pretrained-vbb": ("spot-cpu-pretrained/predictions/vision_bbox_and_bbox",
                            "SPOT, BBox + visual (pretrained EfficientNet-Lite0)",
                            ["first_frame", "current_frame", "history", "prompts"],
                            "spvtp-bench spot reference, preset cpu-pretrained"),
    "lerobot-act": ("lerobot/predictions/act", "LeRobot ACT (lerobot-train, 300 steps)",
                    ["first_frame", "current_frame", "history", "prompts"],  # history: the pose of step t
                    "spvtp-bench lerobot reference"),
}


def run(*args: str) -> None:
    r = CliRunner().invoke(cli, [str(a) for a in args])
    if r.exit_code:
        sys.exit(f"spvtp-bench {' '.join(map(str, args))} failed:\n{r.output}")


def small_png(src: Path, name: str, colors: int = 128, scale: float = 1.0) -> None:
    im = Image.open(src).convert("RGB")
    if scale != 1.0:
        im = im.resize((int(im.width * scale), int(im.height * scale)), Image.LANCZOS)
    im.quantize(colors=colors, method=Image.Quantize.MEDIANCUT).save(DOCS / name, optimize=True)


def main(demo: Path, work: Path) -> None:
    root, gt, preds = demo / "egospt-small", demo / "gt", demo / "predictions"
    data = ["--data-root", root, "--manifest", demo / "split_manifest.json", "--cache-dir", demo / "cache"]
    subs = work / "submissions"
    shutil.rmtree(work, ignore_errors=True)
    run("interventions", "--predictor", "prompt-retrieval", *data, "--quiet", "--conditions", CONDITIONS,
        "--out", subs / "prompt-retrieval")
    run("predict", "--predictor", "prompt-retrieval", "--predictor-arg", "weight=2.5", *data, "--quiet",
        "--out", subs / "prompt-retrieval-w2.5" / "predictions.parquet")
    cards = {name: (name, inputs) for name, inputs in BASELINES.items()}
    cards["prompt-retrieval-w2.5"] = ("prompt-retrieval (weight 2.5)", ["history", "prompts"])
    for folder, (model, inputs) in cards.items():
        d = subs / folder
        d.mkdir(parents=True, exist_ok=True)
        if not any(d.glob("*.parquet")):
            shutil.copy(preds / f"{folder}.parquet", d / "predictions.parquet")
        (d / "submission.json").write_text(json.dumps({
            "model": model, "authors": "spvtp-bench baselines", "inputs": inputs, "parameters": 0,
            "training_seeds": [0], "notes": "a non-learned baseline of spvtp_baselines"}))
    for folder, (src, model, inputs, notes) in REFERENCE_MODELS.items():
        files = sorted((SMALL / src).glob("seed*.parquet"))
        if not files:
            continue
        d = subs / folder
        d.mkdir(parents=True, exist_ok=True)
        for f in files:
            shutil.copy(f, d / f.name)
        (d / "submission.json").write_text(json.dumps({
            "model": model, "authors": "spvtp-bench reference runs", "inputs": inputs, "parameters": None,
            "training_seeds": [int(f.stem.removeprefix("seed")) for f in files], "notes": notes}))
    site = work / "site"
    run("leaderboard", subs, "--gt", gt, "--out", site, "--cache-dir", work / "cache", "--no-build-time")
    shot = work / "leaderboard.png"
    subprocess.run(["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                    "--no-first-run", "--hide-scrollbars", "--window-size=1560,640", f"--screenshot={shot}",
                    (site / "index.html").resolve().as_uri()], check=True, capture_output=True, timeout=120)
    small_png(shot, "leaderboard.png", colors=64)
    figs = work / "figures"
    run("plot", "horizon", *[preds / f"{b}.parquet" for b in BASELINES], "--gt", gt, "--out", figs)
    run("plot", "interventions", subs / "prompt-retrieval", "--gt", gt, "--out", figs)
    run("plot", "episode", preds / "prompt-retrieval.parquet", "--gt", gt, "--data-root", root, "--out", figs)
    run("plot", "chunk", preds / "prompt-retrieval.parquet", "--gt", gt, "--data-root", root, "--out", figs)
    run("plot", "phases", gt, "--data-root", root, "--out", figs)
    run("plot", "prompts", root, "--manifest", demo / "split_manifest.json", "--out", figs)
    for png in sorted(figs.glob("*.png")):
        kind = png.stem.split("-")[0]
        small_png(png, f"{kind}-small.png", scale=0.75 if kind == "prompts" else 1.0)
    print(f"wrote {', '.join(sorted(p.name for p in DOCS.glob('*.png')))} into {DOCS}")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(Path(sys.argv[1]).expanduser(), Path("/tmp/spvtp-docs-assets"))
