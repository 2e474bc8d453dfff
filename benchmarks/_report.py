"""Shared output of the benchmark scripts: one JSON line per row, optionally a JSON file."""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path


def report(rows: Iterable[dict], json_path: str | None = None) -> list[dict]:
    """Print each row as one JSON line as it comes; write them all to ``json_path`` if given."""
    done = []
    for r in rows:
        print(json.dumps(r), flush=True)
        done.append(r)
    if json_path:
        Path(json_path).write_text(json.dumps(done, indent=1) + "\n")
    return done
