"""patchdata: record, train and evaluate plan-patching skills on simulated Franka tasks.

Importing the package sets the rendering and caching defaults the simulation stack reads
at import time (see :mod:`patchdata._runtime`); nothing heavy is imported here.
"""

from patchdata._runtime import prepare as _prepare

_prepare()

__version__ = "0.1.0"
