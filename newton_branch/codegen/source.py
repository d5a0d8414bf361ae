"""Generated Warp source: written to readable files and imported (Warp rejects ``exec`` source).

Generated modules live under ``$NEWTON_BRANCH_CACHE`` (default ``~/.cache/newton_branch``), named
after what they compute and the hash of their text, so identical configurations reuse both the file
and Warp's kernel cache. Objects a generated module needs (the user's residual as a ``wp.func``)
are handed over through ``lookup(key)``.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
from pathlib import Path

_objects: dict = {}


def register(key: str, obj) -> str:
    """Make ``obj`` available to generated modules as ``lookup(key)``."""
    _objects[key] = obj
    return key


def lookup(key: str):
    return _objects[key]


def cache_dir() -> Path:
    root = Path(os.environ.get("NEWTON_BRANCH_CACHE", Path.home() / ".cache" / "newton_branch"))
    from .. import __version__

    path = root / __version__ / "generated"
    path.mkdir(parents=True, exist_ok=True)
    return path


def load_module(name: str, text: str):
    """Write ``text`` as ``<name>_<hash>.py`` in the cache and import it (once per process)."""
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    mod_name = f"nb_{name}_{digest}"
    if mod_name in sys.modules:
        return sys.modules[mod_name]
    path = cache_dir() / f"{mod_name}.py"
    if not path.exists() or path.read_text() != text:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, path)
    spec = importlib.util.spec_from_file_location(mod_name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[mod_name] = module
    try:
        spec.loader.exec_module(module)
    except Exception:
        del sys.modules[mod_name]
        raise
    return module
