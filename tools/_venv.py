"""Let the ``tools/*.py`` scripts run from any shell: when the package does not import (no activated ``.venv``),
a script re-runs itself with the repository's virtual environment (``$VENV``, default ``.venv``)::

    try:
        import m3d2  # noqa: F401
    except ModuleNotFoundError:
        from _venv import rerun_with_repo_venv

        rerun_with_repo_venv("m3d2")
"""

from __future__ import annotations

import os
import sys
from pathlib import Path


def rerun_with_repo_venv(package: str) -> None:
    """Re-execute this script with the repository venv's Python (called when ``package`` does not import), or
    exit with a message saying how to create the venv."""
    repo = Path(__file__).resolve().parents[1]
    venv = Path(os.environ.get("VENV", ".venv"))
    python = (venv if venv.is_absolute() else repo / venv) / "bin" / "python"
    if python.is_file() and Path(sys.prefix).resolve() != python.parent.parent.resolve():
        os.execv(str(python), [str(python), *sys.argv])
    sys.exit(f"{sys.argv[0]}: '{package}' is not installed for {sys.executable}; run 'make setup' in {repo}, then "
             f"run the script again (it uses {python} by itself)")
