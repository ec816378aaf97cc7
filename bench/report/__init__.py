"""Reporting: everything that reads a finished run (``results.csv``) and draws or ranks it.

- ``run_report``: ``meshmark report``, the Wang et al. 2010 tables and plots of one run;
- ``tables``, ``plots``, ``stats``: Markdown/CSV tables, matplotlib figures, detection statistics;
- ``compare``: the nightly regression check of two CSVs;
- ``leaderboard`` (with ``htmlpage``): one ranking of several runs, as HTML, LaTeX and Markdown;
- ``render``, ``localmap``: shaded renderings and heat maps, per-vertex values as coloured PLY;
- ``paper_figures``: the seed paper's figures and tables drawn from a run's rows.

It imports ``bench.sweep`` (for the CSV columns and the file writer), ``bench.metrics``, ``attacks``
and ``watermark``; nothing in ``bench.sweep`` or below imports it.
"""
