"""Non-learned baselines that bound the leaderboard from below (import name ``spvtp_baselines``)."""
