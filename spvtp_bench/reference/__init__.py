"""Regenerate the committed reference results and the README passages that quote them.

Everything under ``reference_results/synthetic-<scale>/`` and every generated block of ``README.md`` comes from
:func:`regenerate` (``baselines``), ``spot.regenerate`` (SPOT's runs, ``spot/``), ``lerobot.regenerate``
(LeRobot's, ``lerobot/``) and :func:`readme_blocks` (``readme``); nothing is typed in by hand. This package
stands above ``demo``: it orchestrates whole commands. ``tests/test_reference.py`` runs the same code on the tiny
scale and compares with the committed files, and checks that the README's blocks are the rendering of the
committed JSON.

Regenerate (see CONTRIBUTING.md, "Golden files")::

    spvtp-bench reference --scale tiny  --work /tmp/ref-tiny
    spvtp-bench reference --scale small --work /tmp/ref-small --readme README.md
    spvtp-bench reference --scale full --width 128 --height 72 --work /tmp/ref-full --readme README.md

- ``baselines``: the simple baselines' folder (``<baseline>.json``, ``stats.json``, ``timing.json``,
  ``interventions/``), the frozen synthetic manifests, and the README passages that quote them.
- ``plan``: the plan engine the reference runs share: a plan's steps (commands), the runner (resumable, the
  trainings ``--jobs`` at a time, timed), ``commands.md``, the committed folder written whole.
- ``spot``: SPOT's reference runs on the engine: the plan, its rules of completeness, reusing committed runs,
  collecting ``spot/``, verifying one run; ``spot_readme``: its README blocks (a table per encoder preset, the
  finding under it, the encoders side by side).
- ``lerobot``: LeRobot's round trip on the engine: the plan, ``lerobot-train``'s resume, collecting ``lerobot/``,
  verifying one run, its README blocks.
- ``request``: what ``spot reference`` and ``lerobot reference`` ask for, checked, then run.
- ``verify``: how far a retrained run is from the committed one; ``probe``: the probe's README block.
- ``closed_loop``: the closed-loop reference on the engine: every reference model rolled out, the agreement of
  the open-loop metrics with success, its README block.
- ``readme``: every generated README block, and rewriting them in place.
"""

from .baselines import (
    INTERVENTION_MODEL,
    PROTOCOLS_ROOT,
    README,
    REFERENCE_ROOT,
    TABLE_COLUMNS,
    TABLE_LABELS,
    freeze_manifest,
    intervention_changes,
    intervention_sentence,
    reference_table,
    regenerate,
    scale_dir,
    stats_sentence,
)
from .readme import read_blocks, readme_blocks, update_readme

__all__ = [
    "INTERVENTION_MODEL", "PROTOCOLS_ROOT", "README", "REFERENCE_ROOT", "TABLE_COLUMNS", "TABLE_LABELS",
    "freeze_manifest", "intervention_changes", "intervention_sentence", "read_blocks", "readme_blocks",
    "reference_table", "regenerate", "scale_dir", "stats_sentence", "update_readme",
]
