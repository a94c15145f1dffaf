"""Where the package's data files (config/, launch/) live, however it was installed.

A relative file path in a parameter resolves against the installed ``share/crawler_sm_adrc``
(colcon, or ``pip install`` which installs the same data files under ``<prefix>/share``), else
against the source tree's top level (editable install, running from a checkout); never against
the current working directory.
"""

from __future__ import annotations

import sys
from functools import lru_cache
from pathlib import Path

PACKAGE = "crawler_sm_adrc"


@lru_cache(maxsize=1)
def share_dir() -> Path:
    """The directory holding ``package.xml`` and ``config/`` for this package."""
    source_top = Path(__file__).resolve().parents[2]
    candidates = []
    try:  # colcon / ROS install: the ament index knows the share directory
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        try:
            candidates.append(Path(get_package_share_directory(PACKAGE)))
        except (PackageNotFoundError, ValueError, LookupError, OSError):
            pass  # not installed with colcon, or AMENT_PREFIX_PATH unset
    except ImportError:
        pass
    # Running from a checkout (editable install, tests) wins over a stale copy in the prefix.
    if (source_top / "package.xml").is_file() and (source_top / "config").is_dir():
        candidates.insert(0, source_top)
    candidates.append(Path(sys.prefix) / "share" / PACKAGE)
    for c in candidates:
        if (c / "config").is_dir():
            return c
    raise FileNotFoundError(f"cannot find the {PACKAGE} share directory (tried {candidates})")


def resolve(path: str | Path) -> Path:
    """An absolute path as given, or a relative one resolved against :func:`share_dir`."""
    p = Path(path).expanduser()
    return p if p.is_absolute() else share_dir() / p


def config_path(*parts: str) -> Path:
    """A file under the package's ``config/`` directory."""
    return share_dir().joinpath("config", *parts)
