"""Reports that redraw the paper's figures (Figs 6-15) and tables from kiro bags and sweeps.

* :mod:`.data` — a run's signals in plotting units (mm, N, J, s) from a bag or a sweep point;
* :mod:`.figures` — the matplotlib figures (Agg backend, PNG);
* :mod:`.tables` — summaries as Markdown / CSV tables;
* :mod:`.build` — ``kiro report`` (bags → figures + metrics.json + metrics.md) and the sweep outputs.
"""
