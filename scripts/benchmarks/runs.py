"""Reading the benchmark's results JSONs back: one key per row, one loader per run folder."""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["row_key", "run_rows"]


def row_key(row: dict) -> tuple:
    """What tells a row from the others of its experiment: ``(source, target, data_vertices, holes,
    variant)`` (the last three None where the experiment has no such variants)."""
    return (row["source"], row["target"], row.get("data_vertices"), row.get("holes"), row.get("variant"))


def run_rows(folder: Path, experiments=None) -> dict:
    """``{(experiment, dataset): {row_key: row}}`` from every results JSON in ``folder`` (the parts
    of an experiment split over several files pooled; only ``experiments``, if given)."""
    out: dict = {}
    for f in sorted(Path(folder).glob("*.json")):
        d = json.loads(f.read_text())
        if "pairs" not in d or "experiment" not in d or (experiments is not None and d["experiment"] not in experiments):
            continue
        rows = out.setdefault((d["experiment"], d["dataset"]), {})
        for r in d["pairs"]:
            if "feature_no_flip" in r:
                rows[row_key(r)] = r
    return out
