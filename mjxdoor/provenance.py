"""Which code produced a result: the commit recorded in exported files and benchmark records."""
from __future__ import annotations

import os
import pathlib
import subprocess

_HERE = pathlib.Path(__file__).parent


def commit(where=_HERE) -> str:
  """The code's commit: ``MJXDOOR_COMMIT`` if set (a copied working tree, as on a rented GPU
  machine, may carry a stale ``.git``), else git's HEAD at ``where``, with ``+dirty`` when
  tracked files differ from it (the result came from uncommitted code); ``unknown`` outside
  a git checkout."""
  if os.environ.get("MJXDOOR_COMMIT"):
    return os.environ["MJXDOOR_COMMIT"]
  git = lambda *args: subprocess.run(["git", *args], capture_output=True, text=True, check=True,
                                     cwd=where).stdout.strip()
  try:
    head = git("rev-parse", "--short", "HEAD")
    return head + ("+dirty" if git("status", "--porcelain", "--untracked-files=no") else "")
  except (OSError, subprocess.CalledProcessError):
    return "unknown"
