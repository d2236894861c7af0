"""Everything that turns scores into something to read, bottom up: ``text`` (the terminal tables of score,
compare, leaderboard and interventions), ``ranking`` (paired differences, tiers, prompt-condition effects),
``submissions`` (one submission folder), ``figures`` (the paper's figures), ``leaderboard/`` (the static site)
and ``paper/`` (the paper's tables as data, results, claims, the report). The words they share (metric columns,
number formats, the order of the conditions) are ``spvtp_bench.wording``, below this folder. A renderer never
imports another renderer above it; ``tests/test_layering.py`` (``WITHIN``) holds the order.
"""
