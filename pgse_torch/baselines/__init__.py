"""Baselines run side by side with PGSE on the same meshes and markers (see ``scripts/benchmark.py``)."""

from .gmds import GMDSMatcher, GMDSResult, gmds_embed

__all__ = ["GMDSMatcher", "GMDSResult", "gmds_embed"]
