"""Where the files CloudNav carries live: the third-party data sets and the web pages.

In a checkout they are ``data/`` and ``web/`` at the top of the repository; an installed wheel has
them as ``cloudnav/data`` and ``cloudnav/web`` (``setup.py`` maps them). A deployment points at other
data sets with ``CLOUDNAV_DATASETS_DIR`` (read by :class:`app.settings.Settings`, not here).
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["ResourceNotFound", "default_datasets_dir", "web_dir"]

_ROOT = Path(__file__).resolve().parents[1]


class ResourceNotFound(FileNotFoundError):
    """Neither the installed copy nor the checkout's folder was found."""


def _find(name: str, marker: str) -> Path:
    candidates = (_ROOT / "cloudnav" / name, _ROOT / name)  # the wheel's copy, then the checkout's
    for candidate in candidates:
        if (candidate / marker).is_file():
            return candidate
    raise ResourceNotFound(
        f"the carried {name!r} folder was found neither in the package nor in the checkout "
        f"({', '.join(str(c) for c in candidates)})"
    )


def default_datasets_dir() -> Path:
    """The carried data sets (the folder with the ``README.md`` index and one folder per source).

    Examples
    --------
    >>> (default_datasets_dir() / "maps" / "g4s_office" / "g4s_y2.yaml").is_file()
    True
    """
    return _find("data", "README.md")


def web_dir() -> Path:
    """The static web pages served by the API (one folder per page, ``static/`` for shared assets).

    Examples
    --------
    >>> (web_dir() / "dashboard" / "index.html").is_file()
    True
    """
    return _find("web", "dashboard/index.html")
