"""The paper's names that several sections' claims share: its tables' labels, and rows and columns as printed
(``reference_results/paper/<label>.json``)."""

from __future__ import annotations

EXTERNAL_BASELINES = "external-baselines"
BASELINE_RESULTS = "baseline-results"
PROMPT_INTERVENTIONS = "prompt-interventions"
PHASE_ANALYSIS = "phase-analysis"
PICK_PLACE = "pick-place-analysis"
PICK_PLACE_HIGH_CONFIDENCE = "pick-place-high-confidence"
BASELINE_INTERVALS = "baseline-confidence-intervals"
PROMPT_NOISE = "prompt-noise"
PROMPT_METRICS = "additional-prompt-metrics"
INFORMATION_SOURCES = "information-source-controls"
OBSERVATION_ENCODER = "observation-encoder-control"
VLA_INSTANCE_ID = "vla-instance-id-diagnostic"
OPENVLA_HISTORY = "openvla-history-diagnostic"
ENCODER_TYPE = "ablation-vision-encoder-type"
ENCODER_SIZE = "ablation-vision-encoder-size"

#: baseline-results' rows, and its seven metric columns (external-baselines prints them too)
PROMPT_ROWS = ("No prompt", "Target only", "Visual", "BBox", "BBox + visual")
MAIN_COLUMNS = ("Pos. L2 (cm)", "FDE (cm)", "Rot. geo. (deg)", "Grip. L1 (mm)", "S@2 (%)", "S@5 (%)", "S@10 (%)")
#: the columns where lower is better (in the others, the success rates, higher is)
LOWER_IS_BETTER = {"Pos. L2 (cm)", "FDE (cm)", "Rot. geo. (deg)", "Grip. L1 (mm)"}
#: the pick/place tables' rows and their two stage definitions (the groups)
PICK_PLACE_ROWS = ("No prompt", "Target only", "BBox + visual")
STAGE_SPLITS = ("Task half", "Contact +-15")
#: prompt-noise's rows below the correct prompt
NOISE_ROWS = ("Jitter 2%", "Jitter 5%", "Jitter 10%", "Jitter 20%", "Scale 0.8", "Scale 0.9", "Scale 1.1", "Scale 1.2",
              "Missing object", "Missing target")
#: the encoder ablations' columns and groups (over all scenes, then per scene)
ENCODER_COLUMNS = ("FDE (cm)", "Pos. L2 (cm)", "Rot. geo. (deg)", "Grip. L1 (mm)")
ENCODER_SCOPES = ("All", "Scene 1", "Scene 2", "Scene 3")
