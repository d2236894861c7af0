"""The paper's side of reporting: its tables as data, the results that fill them, its claims, and the report.

- ``tables``: ``reference_results/paper/<label>.json`` as ``PaperTable`` records (cells as printed, what each
  row and column means), the escapes and the bold rule.
- ``results``: score outputs, folders of predictions, ``compare`` reports and the committed reference rows, as
  ``Results``.
- ``rows``: the rows a ``Results`` contributes to a table, in the table's layout.
- ``render``: a table with its paper rows and new rows, as LaTeX, Markdown or CSV (``make_tables``).
- ``claims/``: the paper's quantitative sentences as checkable statements: the catalogue (``claims/catalogue/``,
  one module per section of the paper) apart from the engine that checks it on the paper and on results.
- ``report``: one Markdown report of a set of results (``spvtp-bench report``).
"""
