"""The closed-loop twin: a predictor's chunks executed in the synthetic world, and whether the task succeeds.

``world`` (the kinematic rules: grasp, carry, release), ``twin`` (an episode's world from the generator's layout),
``rollout`` (one episode driven by a predictor), ``run`` (a run's files), ``expert`` (the calibration predictors:
the demonstration replayed, the scripted oracle), ``calibration``, ``video``. Above ``harness/`` and ``synth/``,
below the reporting.
"""
