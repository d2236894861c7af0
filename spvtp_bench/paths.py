"""Where the repository's committed files live: ``reference_results/`` (the paper's tables as data and our own
reference results), ``protocols/`` (the frozen synthetic split manifests) and ``README.md`` (its generated blocks).
"""

from __future__ import annotations

from pathlib import Path

REPOSITORY = Path(__file__).resolve().parents[1]
REFERENCE_ROOT = REPOSITORY / "reference_results"
PROTOCOLS_ROOT = REPOSITORY / "protocols"
README = REPOSITORY / "README.md"
