"""Where crowdzoo's shipped files live: MJCF assets and pretrained policies.

Both ship with the project (top-level `assets/mjcf/` and `policies/`) and load by path relative to the package:
from a source checkout or an editable install they are the repository's folders; a wheel installs them as data
files under `<prefix>/share/crowdzoo/`. Nothing is downloaded at run time.
"""

from __future__ import annotations

import sys
from pathlib import Path

_REPO = Path(__file__).resolve().parents[1]


def _find(name: str) -> Path:
    for base in (_REPO, Path(sys.prefix) / "share" / "crowdzoo"):
        if (base / name).is_dir():
            return base / name
    return _REPO / name


def assets_dir() -> Path:
    """The MJCF folder (`assets/mjcf`)."""
    return _find("assets") / "mjcf"


def policies_dir() -> Path:
    """The pretrained checkpoints folder (`policies/`), one sub-folder per method with a model card each."""
    return _find("policies")
