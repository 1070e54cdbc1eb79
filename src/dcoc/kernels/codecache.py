"""Specialized kernels kept on disk between processes.

Some kernels are specialized from source text (stencils unrolled for d axes, a gain rule or the number of axes as
a compile-time constant). Compiled from ``exec``'d text they have no file, so numba cannot keep their machine code,
and every process compiled them again (tens of seconds for the parallel sweeps). :func:`load` writes the text once
into a file of the kernel cache folder and imports it from there, so numba's own cache (``cache=True`` in the
text) keeps the compiled code beside it and a later process loads it in well under a second.

The folder is ``$DCOC_KERNEL_CACHE`` if set, else ``$XDG_CACHE_HOME/dcoc/kernels`` (``~/.cache/dcoc/kernels``);
``DCOC_KERNEL_CACHE=off`` (or a folder that cannot be written) uses a temporary folder of this process instead,
which keeps the code for the process only. A file's name holds a hash of its text and of the sources of
:mod:`dcoc.kernels` (the kernels the text calls into: numba's cache does not notice when a called function
changes), so a changed kernel is a new file and a stale one is never loaded. A file is created whole (written
aside, then linked into place) and never rewritten: a rewrite would change its time stamp, which numba's cache
checks, and the processes that had compiled it would compile again. Removing the folder is always safe.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import sys
import tempfile
from pathlib import Path

__all__ = ["load", "specialize", "cache_folder", "ENV"]

ENV = "DCOC_KERNEL_CACHE"


@functools.lru_cache(maxsize=None)
def _sources_stamp() -> str:
    """A hash of the kernel package's sources, which the generated kernels call into."""
    h = hashlib.sha256()
    for path in sorted(Path(__file__).parent.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=folder, prefix=".probe-", delete=True)
        probe.close()
        return True
    except OSError:
        return False


@functools.lru_cache(maxsize=None)
def _folder(setting: str | None) -> Path:
    if setting and setting.lower() != "off":
        folder = Path(setting).expanduser()
    elif setting is None:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        folder = Path(base) / "dcoc" / "kernels"
    else:
        folder = None
    if folder is None or not _writable(folder):
        folder = Path(tempfile.mkdtemp(prefix="dcoc-kernels-"))
    return folder


def cache_folder() -> Path:
    """The folder the specialized kernels are kept in (see the module docstring)."""
    return _folder(os.environ.get(ENV))


def _create(path: Path, text: str) -> None:
    """Create ``path`` holding ``text`` unless it exists: written aside and linked into place, so a reader never
    sees part of it and an existing file (maybe another process's, with numba's cache beside it) stays as it is."""
    if path.exists():
        return
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}-", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        try:
            os.link(tmp, path)
        except FileExistsError:
            pass
        except OSError:  # a file system without hard links
            if not path.exists():
                os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


_LOADED: dict = {}


def load(tag: str, text: str):
    """The module made from the source ``text`` (imported from the kernel cache; one module per text and process).
    ``tag`` names the file (letters, digits and underscores)."""
    if not tag.replace("_", "").isalnum():
        raise ValueError(f"tag must be letters, digits and underscores, got {tag!r}")
    key = hashlib.sha256((_sources_stamp() + "\n" + text).encode()).hexdigest()[:24]
    name = f"dcoc_kernel_{tag}_{key}"
    module = _LOADED.get(name)
    if module is not None:
        return module
    path = cache_folder() / f"{name}.py"
    _create(path, text)
    if path.read_text(encoding="utf-8") != text:  # damaged (not by us: we never rewrite): keep it out of the way
        path = Path(tempfile.mkdtemp(prefix="dcoc-kernels-")) / f"{name}.py"
        _create(path, text)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise
    _LOADED[name] = module
    return module


def specialize(template: str, lines: str):
    """The module made of the kernel template ``template`` (a file of :mod:`dcoc.kernels`, such as
    ``"sweep_source.py"``) followed by the specializing ``lines``, which rebind its module-level names."""
    text = (Path(__file__).parent / template).read_text(encoding="utf-8")
    return load(Path(template).stem.removesuffix("_source"), text + "\n\n# specialization\n" + lines)
