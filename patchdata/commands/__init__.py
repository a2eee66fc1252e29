"""One module per ``patchdata`` subcommand (see :mod:`patchdata.cli`).

The CLI is the one roof allowed to import every layer (``eval``, ``trainers``,
``recorders`` and ``patchdata``), and it does so lazily: upper layers are imported inside
each subcommand's ``run``, never at module level, so ``patchdata --help`` stays instant and
the core library never depends on its siblings (tests/test_layering.py checks both).
"""
