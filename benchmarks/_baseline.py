"""Shared by the benchmarks that compare this checkout with an earlier commit side by side
(throughput_against.py, startup.py): the baseline checked out into a temporary git worktree,
and the order of the two sides in each round."""

from __future__ import annotations

import contextlib
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@contextlib.contextmanager
def baseline_worktree(commit: str) -> Iterator[Path]:
    """The tree of ``commit`` in a temporary git worktree, removed afterwards. A side is
    imported from its tree by running there (cwd first on sys.path) with PYTHONPATH set."""
    with tempfile.TemporaryDirectory(prefix="jaxslosh-baseline-") as tmp:
        tree = Path(tmp) / "tree"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-f",
                        str(tree), commit], check=True, capture_output=True)
        try:
            yield tree
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                            str(tree)], check=False, capture_output=True)


def sides(baseline: Path, k: int) -> list[tuple[str, Path]]:
    """Round ``k``'s order of ("baseline", tree) and ("today", ROOT): alternating, so the
    machine's drift (10-30 % from minute to minute) falls on both alike."""
    order = [("baseline", baseline), ("today", ROOT)]
    return order if k % 2 == 0 else order[::-1]
