"""What the benchmark scripts share: the protocol's pairs and truth (:mod:`.protocol`), the machine
record (:mod:`.machine`), results read back (:mod:`.runs`) and synthetic LBP problems (:mod:`.problems`).

The scripts in ``scripts/`` import it as ``benchmarks`` (their folder is on ``sys.path`` when run
as ``python scripts/NAME.py``; pytest adds it through ``pythonpath`` in pyproject.toml).
"""

from .machine import machine, rss_mb
from .problems import random_lbp_problem
from .protocol import (
                       DATA,
                       E5_HOLES,
                       E7_RESOLUTIONS,
                       SHARED,
                       FeatureTruth,
                       corrs,
                       cut_holes,
                       dense_errors,
                       e1_pairs,
                       hole_seed,
                       protocol_pairs,
                       protocol_rows,
                       protocol_template,
                       row_data,
                       shared_available,
                       truth_markers,
)
from .runs import row_key, run_rows

__all__ = ["DATA", "E5_HOLES", "E7_RESOLUTIONS", "SHARED", "FeatureTruth", "corrs", "cut_holes", "dense_errors", "e1_pairs",
           "hole_seed", "machine",
           "protocol_pairs", "protocol_rows", "protocol_template", "random_lbp_problem", "row_data", "row_key", "rss_mb",
           "run_rows",
           "shared_available", "truth_markers"]
