"""The on-disk cache: where it lives, what invalidates it, and atomic ``.npz`` writes.

Two things are cached, both derived data that are slow to make and exact to store: ETH-UCY's resampled recordings
(`crowdzoo.scenarios.eth_ucy.recording`, ``<root>/eth_ucy/``) and the map scenarios' val and test episodes with
their recorded crowds (`crowdzoo.scenarios.maps.recorded_episode`, ``<root>/maps/``). The root is
``$CROWDZOO_CACHE``, else ``~/.cache/crowdzoo``; ``CROWDZOO_CACHE=off`` turns the on-disk cache off (everything is
then computed in each process). Deleting the folder at any time is safe: what is missing is made again.

A cached map episode is valid for the code that made it: its folder is named by `code_key` (crowdzoo's version, a
sha256 of the package's ``.py`` sources, and the numpy and numba versions, which the float math depends on), so
any change of the code starts a fresh folder and `prune` keeps the newest few. A file that cannot be read is
made again, with a warning.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

CACHE_ENV_VAR = "CROWDZOO_CACHE"
"""Environment variable overriding the cache root (default ``~/.cache/crowdzoo``; ``off`` disables it)."""
_OFF = {"off", "0", "false", "no", "none"}
KEEP_VERSIONS = 4
"""Code versions whose cached map episodes `prune` keeps (the most recently used): two checkouts in turn, say."""


def cache_root() -> Path | None:
    """The cache root: ``$CROWDZOO_CACHE`` or ``~/.cache/crowdzoo``; None when ``CROWDZOO_CACHE=off``."""
    root = os.environ.get(CACHE_ENV_VAR, "")
    if root and root.strip().lower() in _OFF:
        return None
    return Path(root).expanduser() if root else Path("~/.cache/crowdzoo").expanduser()


def sha256_files(files: Sequence[Path], root: Path) -> str:
    """sha256 over files' paths (relative to `root`) and contents, in the given order."""
    h = hashlib.sha256()
    for f in files:
        h.update(f.relative_to(root).as_posix().encode() + b"\0")
        h.update(hashlib.sha256(f.read_bytes()).digest())
    return h.hexdigest()


_HASHES: dict[str, str] = {}


def source_hash() -> str:
    """sha256 of the crowdzoo package's ``.py`` sources (paths and contents), computed once per process."""
    root = Path(__file__).resolve().parent
    key = str(root)
    if key not in _HASHES:
        _HASHES[key] = sha256_files(sorted(root.rglob("*.py")), root)
    return _HASHES[key]


def code_key() -> str:
    """20 hex digits naming the code a cached result was made by: crowdzoo's version and sources, numpy, numba."""
    import numba

    import crowdzoo

    text = "\0".join([crowdzoo.__version__, source_hash(), np.__version__, numba.__version__])
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def prune(folder: Path, keep: int = KEEP_VERSIONS) -> None:
    """Delete all but the `keep` most recently modified sub-folders of `folder` (older code versions' caches)."""
    try:
        subs = sorted((p for p in folder.iterdir() if p.is_dir()), key=lambda p: p.stat().st_mtime, reverse=True)
    except OSError:
        return
    for old in subs[keep:]:
        shutil.rmtree(old, ignore_errors=True)


def load_npz(path: Path) -> dict[str, np.ndarray] | None:
    """The arrays of a cache file, or None when it is missing or unreadable (then with a warning)."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except Exception as exc:  # noqa: BLE001  any damage (a cut zip, a bad member, zlib) only costs a remake
        warnings.warn(f"ignoring unreadable cache file {path}: {exc}", stacklevel=3)
        return None


def save_npz(path: Path, *, compress: bool = False, **arrays) -> None:
    """Write `arrays` to `path` atomically (a temporary file, then a rename), so readers never see half a file.

    A folder that cannot be written (a read-only home) warns and goes on: the cache only saves time.
    """
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp.npz")
        try:
            with os.fdopen(fd, "wb") as f:
                (np.savez_compressed if compress else np.savez)(f, **arrays)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError as exc:
        warnings.warn(f"could not write the cache file {path}: {exc}", stacklevel=3)
