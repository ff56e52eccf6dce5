"""Where the running flexspine came from: version and git commit, for run records (``run.json``).

:func:`provenance` returns ``{"flexspine_version", "commit", "commit_dirty", "commit_source"}``:

* the package runs from a git checkout (an editable install, or the source tree):
  ``commit`` is that checkout's ``HEAD`` (worktrees and packed refs included),
  ``commit_dirty`` whether tracked files differ from it, ``commit_source`` "checkout";
* installed by pip from a git URL (``pip install git+https://...``): the commit pip
  recorded in ``direct_url.json`` (``commit_source`` "pip vcs_info");
* installed by pip from a local folder that is a git checkout (``pip install .``, the
  README's set-up): that folder's ``HEAD`` at run time, ``commit_source``
  "install folder" -- exact unless the folder was changed after the install;
* otherwise ``commit`` is None and ``commit_source`` says why.
"""

from __future__ import annotations

import json
import os
import subprocess
from typing import Any, Dict, Optional, Tuple
from urllib.parse import unquote, urlparse

__all__ = ["provenance", "git_commit"]

_GIT_TIMEOUT = 5.0


def _git(folder: str, *args: str) -> Optional[str]:
    try:
        p = subprocess.run(["git", "-C", folder, *args], capture_output=True, text=True, timeout=_GIT_TIMEOUT)
    except (OSError, subprocess.SubprocessError):
        return None
    return p.stdout.strip() if p.returncode == 0 else None


def git_commit(folder: str) -> Tuple[Optional[str], Optional[bool]]:
    """``(HEAD commit, dirty)`` of the git checkout holding ``folder``; ``(None, None)`` if it is none.

    Parameters
    ----------
    folder : str
        Any folder inside the checkout.

    Returns
    -------
    tuple
        The 40-hex commit (or None) and whether tracked files differ from it (or None).
    """
    if not os.path.isdir(folder):
        return None, None
    commit = _git(folder, "rev-parse", "--verify", "HEAD")
    if not commit:
        return None, None
    status = _git(folder, "status", "--porcelain", "--untracked-files=no")
    return commit, (None if status is None else bool(status))


def _direct_url() -> Optional[Dict[str, Any]]:
    try:
        from importlib.metadata import PackageNotFoundError, distribution
    except ImportError:  # pragma: no cover - Python < 3.8
        return None
    try:
        text = distribution("flexspine").read_text("direct_url.json")
    except PackageNotFoundError:
        return None
    if not text:
        return None
    try:
        data = json.loads(text)
    except ValueError:
        return None
    return data if isinstance(data, dict) else None


def provenance() -> Dict[str, Any]:
    """Version and commit of the running flexspine (see the module docstring).

    Returns
    -------
    dict
        ``flexspine_version`` (str), ``commit`` (str or None), ``commit_dirty`` (bool or
        None), ``commit_source`` (str).
    """
    from flexspine import __version__

    out: Dict[str, Any] = {"flexspine_version": __version__, "commit": None, "commit_dirty": None,
                           "commit_source": "not a git checkout and no commit recorded by pip"}
    here = os.path.dirname(os.path.abspath(__file__))
    commit, dirty = git_commit(here)
    if commit:
        out.update(commit=commit, commit_dirty=dirty, commit_source="checkout")
        return out
    info = _direct_url()
    if info:
        vcs = info.get("vcs_info")
        if isinstance(vcs, dict) and vcs.get("commit_id"):
            out.update(commit=str(vcs["commit_id"]), commit_source="pip vcs_info")
            return out
        url = info.get("url", "")
        if isinstance(url, str) and url.startswith("file://"):
            folder = unquote(urlparse(url).path)
            commit, dirty = git_commit(folder)
            if commit:
                out.update(commit=commit, commit_dirty=dirty, commit_source=f"install folder {folder}")
    return out
