"""``python -m patchdata`` runs the CLI."""

import sys

from patchdata.cli import main

sys.exit(main())
