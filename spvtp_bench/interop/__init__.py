"""EgoSPT in other toolkits' formats: ``lerobot`` writes a LeRobot v3 dataset (``spvtp-bench export lerobot``).

Each exporter imports its toolkit lazily, inside the functions that need it, so ``import spvtp_bench.interop``
works without any extra installed.
"""

from .lerobot import LeRobotExportPlan, export_lerobot, plan_lerobot_export, require_lerobot

__all__ = ["LeRobotExportPlan", "export_lerobot", "plan_lerobot_export", "require_lerobot"]
