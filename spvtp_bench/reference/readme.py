"""The README's generated blocks (``<!-- generated:NAME -->`` ... ``<!-- /generated -->``), baselines and SPOT
alike, rendered from the committed reference JSON; ``update_readme`` rewrites them in place.
"""

from __future__ import annotations

import re
from pathlib import Path

from ..io import atomic_write_text
from ..paths import README, REFERENCE_ROOT
from .baselines import INTERVENTION_MODEL, intervention_sentence, reference_table, scale_dir, stats_sentence
from .closed_loop import readme_block as closed_loop_block
from .lerobot import lerobot_blocks
from .probe import probe_blocks
from .spot_readme import spot_blocks


def readme_blocks(reference_root: str | Path = REFERENCE_ROOT) -> dict[str, str]:
    """Every generated README block, by name, from the committed reference JSON."""
    blocks = {}
    for scale in ("small", "full"):
        folder = scale_dir(scale, reference_root)
        if (folder / "stats.json").is_file():
            blocks[f"reference-{scale}"] = reference_table(folder)
            blocks[f"stats-{scale}"] = stats_sentence(folder)
        if (folder / "interventions" / f"{INTERVENTION_MODEL}.json").is_file():
            blocks[f"interventions-{scale}"] = intervention_sentence(folder)
    blocks.update(spot_blocks(reference_root))
    blocks.update(lerobot_blocks(reference_root))
    blocks.update(probe_blocks(reference_root))
    for scale in ("small",):
        cl = scale_dir(scale, reference_root) / "closed-loop"
        if (cl / "agreement.json").is_file():
            blocks[f"closed-loop-{scale}"] = closed_loop_block(cl)
    return blocks


_BLOCK = re.compile(r"(<!-- generated:(?P<name>[a-z0-9-]+) -->\n)(?P<body>.*?)\n?<!-- /generated -->", re.S)


def read_blocks(text: str) -> dict[str, str]:
    """The generated blocks of a README text, by name."""
    return {m["name"]: m["body"] for m in _BLOCK.finditer(text)}


def update_readme(readme: str | Path = README, reference_root: str | Path = REFERENCE_ROOT) -> list[str]:
    """Rewrite the README's generated blocks in place; returns the names rewritten."""
    path = Path(readme).expanduser()
    text = path.read_text(encoding="utf-8")
    blocks = readme_blocks(reference_root)
    done: list[str] = []

    def sub(m: re.Match[str]) -> str:
        if m["name"] not in blocks:
            return m.group(0)
        done.append(m["name"])
        return m.group(1) + blocks[m["name"]] + "\n<!-- /generated -->"

    atomic_write_text(path, _BLOCK.sub(sub, text))
    return done
