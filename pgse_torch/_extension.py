"""Loading the optional C extensions (built by ``pip install``, called through ctypes)."""

from __future__ import annotations

import ctypes
import importlib
import logging

logger = logging.getLogger(__name__)

__all__ = ["load_extension"]


def load_extension(module: str, signatures: dict, fallback: str) -> ctypes.CDLL | None:
    """The extension module ``module`` (e.g. ``"pgse_torch._sweep_native"``) as a ctypes library
    whose functions ``signatures`` (``{name: (restype, argtypes)}``) are declared, or None where it
    was not built (logged: ``fallback`` says what runs instead)."""
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:
        logger.info("%s not built (%s); using %s", module, exc, fallback)
        return None
    lib = ctypes.CDLL(mod.__file__)
    for name, (restype, argtypes) in signatures.items():
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = restype, argtypes
    return lib
