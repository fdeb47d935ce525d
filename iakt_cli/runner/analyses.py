"""The analyses an experiment file's ``analysis`` names: the generic summary and papers A's and
B's (:mod:`~iakt_cli.runner.analysis` holds what they share)."""

from iakt_cli.runner import analysis, paper_a, paper_b

ANALYSES = {a.name: a for a in (analysis.SUMMARY, *paper_a.ANALYSES, *paper_b.ANALYSES)}
