"""Where shipped files (config, models, town recipes) and caches live.

Resolution order for shipped data: the source checkout (``<repo>/config``), then the ament share
directory of an installed package (``<prefix>/share/gp3_ros``). ``ament_index_python`` raises in a
plain venv, so it is only a fallback.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent.parent
_SOURCE_ROOT = PACKAGE_DIR.parent


def share_dir() -> Path:
    """Directory holding ``config/`` and ``models/`` (source checkout or installed share)."""
    if (_SOURCE_ROOT / "config").is_dir() and (_SOURCE_ROOT / "package.xml").is_file():
        return _SOURCE_ROOT
    # colcon/pip install: <prefix>/lib/pythonX.Y/site-packages/gp3_ros -> <prefix>/share/gp3_ros
    candidates = [PACKAGE_DIR.parents[3] / "share" / "gp3_ros" if len(PACKAGE_DIR.parents) > 3
                  else Path(sys.prefix), Path(sys.prefix) / "share" / "gp3_ros"]
    try:  # pragma: no cover - only on a sourced ROS install
        from ament_index_python.packages import get_package_share_directory

        candidates.insert(0, Path(get_package_share_directory("gp3_ros")))
    except Exception:
        pass
    for c in candidates:
        if (c / "config").is_dir():
            return c
    return _SOURCE_ROOT


def config_dir() -> Path:
    return share_dir() / "config"


def models_dir() -> Path:
    return share_dir() / "models"


def cache_dir() -> Path:
    """Build cache for generated towns and demand (``GP3_CACHE`` overrides)."""
    root = os.environ.get("GP3_CACHE")
    path = Path(root) if root else Path.home() / ".cache" / "gp3_ros"
    path.mkdir(parents=True, exist_ok=True)
    return path
