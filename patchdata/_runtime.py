"""Process-wide settings the simulation stack needs before it is imported.

robosuite, MuJoCo, numba and pynput read environment variables at import time and print
warnings that are noise for a user of patchdata. :func:`prepare` sets sensible defaults
(without overriding what the user set) and silences that noise; every module that imports
robosuite calls it first.
"""

from __future__ import annotations

import os
import tempfile
import warnings

_prepared = False


def prepare() -> None:
    """Set rendering/caching environment defaults and silence import-time noise (idempotent)."""
    global _prepared
    if _prepared:
        return
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        # robosuite.devices imports pynput, which fails without a display
        os.environ.setdefault("PYNPUT_BACKEND", "dummy")
    os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(tempfile.gettempdir(), "patchdata-numba"))
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    os.environ.setdefault("HF_HUB_DISABLE_TELEMETRY", "1")
    os.environ.setdefault("RERUN_ANALYTICS", "0")
    warnings.filterwarnings("ignore", category=SyntaxWarning)
    warnings.filterwarnings("ignore", category=DeprecationWarning)
    warnings.filterwarnings("ignore", message=".*macro.*")
    _prepared = True


def import_robosuite():
    """Import robosuite quietly and return the module.

    robosuite reads optional overrides from ``robosuite.macros_private``; a module holding
    patchdata's overrides is registered under that name before the import, which is
    robosuite's own mechanism for configuring its macros (and stops the "no private macro
    file" warning).
    """
    prepare()
    import sys
    import types

    if "robosuite" not in sys.modules:
        macros = types.ModuleType("robosuite.macros_private")
        macros.CONSOLE_LOGGING_LEVEL = "ERROR"
        macros.IMAGE_CONVENTION = "opencv"
        sys.modules["robosuite.macros_private"] = macros
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import robosuite  # noqa: F401
    return sys.modules["robosuite"]


def limit_threads(n: int) -> None:
    """Size torch's and the BLAS/OpenMP thread pools to the ``n`` cores this process owns.

    Under contention torch with its default threads ran 14-25x slower on 2 cores; a
    simulator worker owns one core. Environment variables are set for libraries that are
    not loaded yet (torch sizes its pool from ``OMP_NUM_THREADS`` when it is imported later);
    torch, if already imported, is told directly.
    """
    import sys

    n = max(1, int(n))
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[name] = str(n)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(n)
