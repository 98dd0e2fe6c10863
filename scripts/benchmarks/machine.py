"""The machine and commit a benchmark ran on, recorded with every result."""

from __future__ import annotations

import os
import platform
import resource
import subprocess
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[2]

__all__ = ["machine", "rss_mb"]


def machine(root: Path = ROOT) -> dict:
    """Cores, platform, versions, torch threads, and the commit of ``root`` (``dirty``: tracked
    files differ from it, so the figures are not that commit's)."""
    def git(*args):
        return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True).stdout.strip()
    return {"cores": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
            "torch": torch.__version__, "torch_threads": torch.get_num_threads(), "commit": git("rev-parse", "--short", "HEAD"),
            "dirty": bool(git("status", "--porcelain", "--untracked-files=no"))}


def rss_mb() -> float:
    """Peak resident memory of this process so far, MiB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
