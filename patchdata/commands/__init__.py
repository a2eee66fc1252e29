"""One module per ``patchdata`` subcommand (see :mod:`patchdata.cli`)."""
