"""Where the package's data files (config/, launch/) live, however it was installed, and every
file name a parameter or a command line gives: the one place file paths are resolved.

A relative file path in a parameter resolves against the installed ``share/crawler_sm_adrc``
(colcon, or ``pip install`` which installs the same data files under ``<prefix>/share``), else
against the source tree's top level (editable install, running from a checkout); never against
the current working directory (:func:`resolve_parameter_file`). A file named on a command line
is taken as given when it exists, else from the package share (:func:`find_file`). Presets
(plant, terrain, sensors) are names under ``config/<kind>/`` or files (:func:`preset_path`).
"""

from __future__ import annotations

import os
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


def preset_path(preset: str | Path, kind: str) -> Path:
    """``'grass'`` -> ``<share>/config/<kind>/grass.yaml``; a path (with / or .yaml) as given."""
    text = str(preset)
    if "/" in text or text.endswith((".yaml", ".yml")):
        return resolve(text)
    return config_path(kind, text + ".yaml")


#: The paper's trial paths by name: the files guidance_node loads (paths.u_path / v_path).
PATH_FILES = {"u": "config/paths/u_path.csv", "v": "config/paths/v_path.yaml"}


def find_file(value: str | os.PathLike, what: str = "file") -> Path:
    """A file as given (relative: to the current directory) if it exists, else relative to the
    package share (``config/...`` works from anywhere). ValueError naming ``what`` if neither."""
    name = str(value)
    p = Path(name).expanduser()
    if p.is_file():
        return p.resolve()
    shared = resolve(name)
    if shared.is_file():
        return shared
    raise ValueError(f"{what} '{name}' not found (nor under {share_dir()})")


def resolve_path_file(value: str | os.PathLike) -> Path:
    """'u' / 'v' -> the package's waypoint file; otherwise :func:`find_file`."""
    key = str(value).lower()
    if key in PATH_FILES:
        return resolve(PATH_FILES[key])
    try:
        return find_file(value, "path file")
    except ValueError:
        raise ValueError(f"path {str(value)!r} is neither 'u', 'v' nor an existing waypoint file "
                         f"(CSV or YAML; relative: to the current directory or the package "
                         f"share)") from None


def resolve_parameter_file(value: str) -> Path | None:
    """A file parameter of a node: '' is none; relative resolves against the package share
    (never the current directory: a node's working directory is arbitrary)."""
    return resolve(value) if value else None
