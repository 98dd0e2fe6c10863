"""A baseline commit checked out beside this one, for the benchmarks that time both in one run."""

from __future__ import annotations

import contextlib
import subprocess
import sys
import tempfile
from pathlib import Path

__all__ = ["baseline_checkout"]


@contextlib.contextmanager
def baseline_checkout(root: Path, commit: str):
    """A temporary git worktree of ``commit`` (of the repository at ``root``) with its native
    extensions built in place, as ``pip install`` builds them; yields its folder, removed after."""
    tmp = Path(tempfile.mkdtemp(prefix="pgse-baseline-"))
    wt = tmp / "wt"
    subprocess.run(["git", "-C", str(root), "worktree", "add", "--detach", str(wt), commit], check=True,
                   capture_output=True)
    try:
        if (wt / "setup.py").exists():
            subprocess.run([sys.executable, "setup.py", "build_ext", "--inplace"], cwd=wt, capture_output=True)
        yield wt
    finally:
        subprocess.run(["git", "-C", str(root), "worktree", "remove", "--force", str(wt)], capture_output=True)
