"""``iakt run``: experiments as TOML files, expanded into independent runs and executed.

One concept per module:

- :mod:`~iakt_cli.runner.params`: typed parameter tables (strict keys and types);
- :mod:`~iakt_cli.runner.procedures`: the thin adapter from a step kind (teach, iakt, learn,
  replay, evaluate; more by :func:`~iakt_cli.runner.procedures.register`) to today's functions;
- :mod:`~iakt_cli.runner.schema`: reading and validating an experiment file;
- :mod:`~iakt_cli.runner.expand`: the experiment (its record) as a list of independent runs;
- :mod:`~iakt_cli.runner.execute`: one run in its own directory (config, logs, done marker);
- :mod:`~iakt_cli.runner.dispatch`: local processes or Dask, resume, the output lock;
- :mod:`~iakt_cli.runner.analysis`, :mod:`~iakt_cli.runner.paper_a` and ``paper_b``: results.md,
  results.csv and figures from the runs' logs, through ``iakt evaluate``'s code;
  :mod:`~iakt_cli.runner.analyses` lists them.
"""
