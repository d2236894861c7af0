"""Everything that turns scores into something to read, bottom up: ``text`` (labels, number formats, terminal
tables: the wording every renderer shares), ``ranking`` (paired differences, tiers, prompt-condition effects),
``submissions`` (one submission folder), ``figures`` (the paper's figures), ``leaderboard/`` (the static site)
and ``paper/`` (the paper's tables as data, results, claims, the report). A renderer never imports another
renderer; ``tests/test_layering.py`` holds the order.
"""
