"""Where templates are cached on disk, and under which key.

Building a template (all-pairs exact geodesics, samples, symmetry) costs about a minute at
3,000 vertices; matching against a cached one costs seconds. ``pgse match`` and ``pgse label``
cache templates by default in :func:`default_cache_dir`; the Python API caches where
``PGSEMatcher.from_mesh(cache_dir=...)`` says.

A cache entry is a matcher's ``state_dict`` (tensors only; settings are the caller's),
named by the SHA-1 of the template mesh's content and of every setting that changes the
tensors (:func:`template_path`). Entries are written atomically, so concurrent writers
(labelling workers) cannot leave a torn file; an unreadable entry is rebuilt.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

__all__ = ["CACHE_VERSION", "CACHE_ENV", "default_cache_dir", "template_path"]

#: bump when anything that changes cached template tensors changes
CACHE_VERSION = 1
#: environment variable that overrides :func:`default_cache_dir`
CACHE_ENV = "PGSE_CACHE_DIR"


def default_cache_dir() -> Path:
    """``$PGSE_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/pgse_torch``, else ``~/.cache/pgse_torch``."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "pgse_torch"


def template_path(cache_dir, content_hash: str, num_model_samples: int, model_target_vertices, template_backend: str,
                  template_seed: int, dtype) -> Path:
    """The cache file of a template with this mesh content and these build settings."""
    h = hashlib.sha1(content_hash.encode())
    h.update(repr((CACHE_VERSION, num_model_samples, model_target_vertices, template_backend, template_seed, str(dtype))).encode())
    return Path(os.fspath(cache_dir)) / f"template-{h.hexdigest()[:20]}.pt"
