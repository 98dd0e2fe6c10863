"""Where templates (and labels) are cached on disk, and under which keys.

Building a template (all-pairs exact geodesics, samples; its modes where a setting needs them) costs about a minute at
3,000 vertices; matching against a cached one costs seconds. ``pgse match`` and ``pgse label``
cache templates by default in :func:`default_cache_dir`; the Python API caches where
``PGSEMatcher.from_mesh(cache_dir=...)`` says.

A cache entry is a matcher's ``state_dict`` (tensors only; settings are the caller's),
named by the SHA-1 of the template mesh's content and of every setting that changes the
tensors (:func:`template_path`). Entries are written atomically, so concurrent writers
(labelling workers) cannot leave a torn file; an unreadable entry is rebuilt.

The labels of a data mesh (:class:`pgse_torch.labels.CorrespondenceLabeller`) are cached under
:func:`label_key`: the template's tensors, the settings that change labels, and
:data:`ALGORITHM_VERSION`.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from pathlib import Path

import torch

logger = logging.getLogger(__name__)

__all__ = ["CACHE_VERSION", "CACHE_ENV", "ALGORITHM_VERSION", "default_cache_dir", "template_path", "read_state",
           "write_state", "label_key"]

#: bump when anything that changes cached template tensors changes
CACHE_VERSION = 2  # 2: templates cached before it were not always what this code builds (docs/notes.md)
#: raised whenever a change of the algorithm changes the labels of the same mesh with the same
#: settings, so labels cached by an older version are not reused (:func:`label_key`)
ALGORITHM_VERSION = 11  # 11: out-read at the extremities where residuals tie is turned; 10: turn_check; 9: settled modes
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
                  template_seed: int, dtype, fill_holes: bool = False, fill_method: str = "fan") -> Path:
    """The cache file of a template with this mesh content and these build settings
    (``fill_holes``: its holes closed for the geodesics and spectrum, by ``fill_method``; the
    "fan" fill keeps the key it had before the methods)."""
    h = hashlib.sha1(content_hash.encode())
    build = (CACHE_VERSION, num_model_samples, model_target_vertices, template_backend, template_seed, str(dtype),
             bool(fill_holes)) + ((fill_method,) if fill_holes and fill_method != "fan" else ())
    h.update(repr(build).encode())
    return Path(os.fspath(cache_dir)) / f"template-{h.hexdigest()[:20]}.pt"


def read_state(path) -> dict | None:
    """The tensors of a cached template (its settings dropped: they are the caller's), or None if
    the entry is missing or unreadable (then it is rebuilt)."""
    path = os.fspath(path)
    if not os.path.exists(path):
        return None
    try:
        logger.info("template cache hit: %s", path)
        state = torch.load(path, map_location="cpu", weights_only=True)
        state.pop("_extra_state", None)
        return state
    except Exception as exc:  # a corrupt cache file is rebuilt, not fatal
        logger.warning("ignoring unreadable template cache %s (%s)", path, exc)
        return None


def write_state(state: dict, path) -> None:
    """Write a state dict atomically (a temporary file, then a rename)."""
    tmp = f"{os.fspath(path)}.tmp{os.getpid()}"
    torch.save(state, tmp)
    os.replace(tmp, path)


def label_key(matcher) -> str:
    """Hash of the template tensors (its modes included), the settings that change labels and
    :data:`ALGORITHM_VERSION`."""
    h = hashlib.sha1(f"algorithm {ALGORITHM_VERSION}\n".encode())
    for name in ("geodesics", "samples", "model_index", "model_faces", "modes"):
        h.update(getattr(matcher, name).numpy().tobytes())
    settings = {k: v for k, v in matcher.settings().items() if k not in ("max_memory", "kernel")}
    if not settings.get("fill_holes"):  # off (on by default since 6eea366): the key it had before the option
        settings.pop("fill_holes", None)
    if settings.get("hole_fill") == "fan":  # the default: the key it had before the option
        settings.pop("hole_fill", None)
    if settings.get("turn_judge") == "curvature":  # likewise
        settings.pop("turn_judge", None)
    if settings.get("geodesic_units") == "diameter":  # likewise
        settings.pop("geodesic_units", None)
    if not settings.get("units_check"):  # likewise
        settings.pop("units_check", None)
    if settings.get("turn_check", True):  # the default since algorithm 10
        settings.pop("turn_check", None)
    h.update(json.dumps(settings, sort_keys=True, default=str).encode())
    return h.hexdigest()
