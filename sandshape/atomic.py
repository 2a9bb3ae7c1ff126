"""Output files that are whole or absent: atomic writes and up-front checks of output paths.

Every file sandshape writes (JSON, CSV, NPZ/NPY goal files, figures, policies) goes through
``atomic_write``: the bytes go to a temporary file in the target's own folder, are flushed to
disk, and only then ``os.replace`` renames it over the target. A full disk, a crash or Ctrl-C
part-way leaves the old file (if any) byte for byte as it was and no stray temporary file.

Commands call ``prepare_outputs`` before any work starts: it resolves every output to its real
path (symlinks followed), refuses one that is an input or another output of the same command,
one under a regular file, in a read-only folder, a directory where a file is wanted, or a
suffix whose format cannot be written. ``created_folders`` then creates the missing folders,
also before the work (a folder that cannot be made fails there), and an error or interrupt
later removes them again (:func:`discard_created_folders`). Inside ``all_or_none()`` every
write is staged and the files are renamed into place together when the block ends, so a
command that fails at its last output leaves none of its outputs behind.

Examples
--------
>>> with atomic_write("results/summary.json", "w") as handle:  # doctest: +SKIP
...     json.dump(data, handle)
>>> write_text_atomic("notes.txt", "hello\\n")  # doctest: +SKIP
>>> save_figure(figure, "plot.pdf", dpi=100)  # doctest: +SKIP
"""

from __future__ import annotations

import contextlib
import errno
import fnmatch
import os
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from sandshape.errors import OutputError

#: Figure formats that ``save_figure`` writes (matplotlib's Agg and vector back ends).
FIGURE_FORMATS = ("png", "pdf", "svg", "svgz", "eps", "ps", "jpg", "jpeg", "tif", "tiff", "webp")


def real_path(path: str | Path) -> Path:
    """The absolute path with every symlink resolved (a dangling link gives its target).

    Raises
    ------
    OutputError
        On a symlink loop.
    """
    _loop_check(Path(path).expanduser())
    return Path(os.path.realpath(Path(path).expanduser()))


def _loop_check(path: Path) -> None:
    try:
        os.stat(path)
    except OSError as err:
        if err.errno == errno.ELOOP:
            raise OutputError(f"{path}: symlink loop") from None


def _mode_for(target: Path) -> int:
    """Permission bits for a new file: the old file's, else 0o666 minus the umask."""
    try:
        return target.stat().st_mode & 0o7777
    except OSError:
        mask = os.umask(0)
        os.umask(mask)
        return 0o666 & ~mask


#: Open ``all_or_none`` blocks: each collects (temporary file, target) pairs to rename at the end.
_STAGED: list[list[tuple[str, Path]]] = []

#: Folders ``created_folders`` made, so that a failed command can remove them again.
_MADE: list[Path] = []


@contextlib.contextmanager
def all_or_none() -> Iterator[None]:
    """Write every file of the block, or none: ``atomic_write`` only stages them meanwhile.

    When the block ends normally, every staged file is renamed over its target; when it raises
    (an unwritable last output, Ctrl-C), every temporary file is removed and no target changes.
    A nested block joins the outer one.
    """
    if _STAGED:
        yield
        return
    staged: list[tuple[str, Path]] = []
    _STAGED.append(staged)
    try:
        yield
    except BaseException:
        for temp, _ in staged:
            with contextlib.suppress(OSError):
                os.unlink(temp)
        raise
    finally:
        _STAGED.pop()
    for i, (temp, target) in enumerate(staged):
        try:
            os.replace(temp, target)
        except OSError as err:
            for rest, _ in staged[i:]:
                with contextlib.suppress(OSError):
                    os.unlink(rest)
            raise OutputError(f"cannot write {target}: {err.strerror or err}") from None


@contextlib.contextmanager
def atomic_write(path: str | Path, mode: str = "wb", **open_kwargs: Any) -> Iterator[IO]:
    """Open a temporary file next to ``path``; on success rename it over ``path``.

    Parameters
    ----------
    path : str or Path
        Target file. Symlinks are followed (the link stays, its target is replaced); missing
        parent folders are created.
    mode : {"wb", "w"}
        Binary or text; text mode defaults to UTF-8 and ``newline=""`` may be passed for CSV.
    **open_kwargs
        Passed to ``open`` (``encoding``, ``newline``).

    Yields
    ------
    file object
        Write everything to it; it is flushed, fsynced and renamed when the block ends.

    Raises
    ------
    OutputError
        When the file cannot be written (full disk, no permission, a file in place of a
        folder); the old file at ``path`` is then unchanged. Any other exception (Ctrl-C too)
        also removes the temporary file and leaves ``path`` alone, then propagates.
    """
    if mode not in ("wb", "w"):
        raise ValueError(f"atomic_write mode must be 'wb' or 'w', got {mode!r}")
    target = real_path(path)
    if mode == "w":
        open_kwargs.setdefault("encoding", "utf-8")
    temp: str | None = None
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        descriptor, temp = tempfile.mkstemp(
            prefix=f".{target.name}.", suffix=".tmp", dir=target.parent
        )
        with os.fdopen(descriptor, mode, **open_kwargs) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(temp, _mode_for(target))
        if _STAGED:  # renamed with the rest of its all_or_none block
            _STAGED[-1].append((temp, target))
        else:
            os.replace(temp, target)
        temp = None
    except OutputError:
        raise
    except OSError as err:
        raise OutputError(
            f"cannot write {target}: {err.strerror or err}; any old file there is unchanged"
        ) from None
    finally:
        if temp is not None:
            with contextlib.suppress(OSError):
                os.unlink(temp)


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the real path written."""
    with atomic_write(path, "wb") as handle:
        handle.write(data)
    return real_path(path)


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically; returns the real path written."""
    with atomic_write(path, "w") as handle:
        handle.write(text)
    return real_path(path)


def figure_format(path: str | Path) -> str:
    """The figure format a path's suffix names; ``OutputError`` if none or unknown."""
    suffix = Path(path).suffix.lower().lstrip(".")
    if suffix not in FIGURE_FORMATS:
        shown = f"suffix '.{suffix}'" if suffix else "no suffix"
        raise OutputError(
            f"{path}: {shown}; a figure needs one of " + ", ".join(f".{f}" for f in FIGURE_FORMATS)
        )
    return suffix


def save_figure(figure: Any, path: str | Path, dpi: int = 100, **savefig_kwargs: Any) -> Path:
    """Write a matplotlib figure atomically in the format its suffix names; returns the path."""
    fmt = figure_format(path)
    with atomic_write(path, "wb") as handle:
        figure.savefig(handle, format=fmt, dpi=dpi, **savefig_kwargs)
    return real_path(path)


# -- checks before the work -----------------------------------------------------------------


@dataclass(frozen=True)
class Output:
    """One output a command will write.

    Parameters
    ----------
    flag : str
        How the user named it (``"--json"``), for messages.
    path : Path
        As given.
    kind : {"file", "figure", "folder"}
        A file, a figure (suffix must name a format), or a folder the command fills.
    suffixes : tuple of str, optional
        Allowed suffixes of a file (lower case, with the dot).
    members : tuple of str
        For a folder: glob patterns of the files written inside it.
    """

    flag: str
    path: Path
    kind: str = "file"
    suffixes: tuple[str, ...] | None = None
    members: tuple[str, ...] = ()


def _nearest_existing(path: Path) -> Path:
    for candidate in (path, *path.parents):
        if candidate.exists() or candidate.is_symlink():
            return candidate
    return Path(path.anchor or "/")


def _check_location(spec: Output, real: Path) -> None:
    name = f"{spec.flag} {spec.path}"
    if spec.kind == "folder":
        if real.exists() and not real.is_dir():
            raise OutputError(f"{name}: is a file, not a folder")
        folder = real
    else:
        if real.is_dir():
            raise OutputError(f"{name}: is a folder, not a file")
        if real.exists() and not os.access(real, os.W_OK):
            raise OutputError(f"{name}: the file exists and is read-only")
        folder = real.parent
    existing = _nearest_existing(folder)
    if not existing.is_dir():
        raise OutputError(
            f"{name}: {existing} is a regular file, so nothing can be written under it"
        )
    if not os.access(existing, os.W_OK | os.X_OK):
        raise OutputError(f"{name}: folder {existing} is not writable")
    if spec.kind == "figure":
        try:
            figure_format(spec.path)
        except OutputError as err:
            raise OutputError(f"{spec.flag} {err}") from None
    elif spec.suffixes is not None and real.suffix.lower() not in spec.suffixes:
        raise OutputError(f"{name}: must end in " + " or ".join(spec.suffixes))


def _claims(spec: Output, real: Path, other: Path) -> bool:
    """Whether writing ``spec`` (at ``real``) would write or remove the file ``other``."""
    if spec.kind != "folder":
        return real == other
    return other.parent == real and any(fnmatch.fnmatch(other.name, m) for m in spec.members)


def prepare_outputs(
    outputs: Sequence[Output], inputs: Mapping[str, str | Path | None] | None = None
) -> dict[str, Path]:
    """Check every output before the work: real paths, no collisions, writable locations.

    Parameters
    ----------
    outputs : sequence of Output
        Outputs of one command; entries with ``path=None`` are skipped.
    inputs : mapping of str to path, optional
        The command's input files by flag (``{"GOAL": path}``); ``None`` values are skipped.

    Returns
    -------
    dict of str to Path
        Real (resolved) path of each output by its flag; write there and report it.

    Raises
    ------
    OutputError
        One line naming the flag: an output that is an input, two outputs on one file, a path
        under a regular file, a read-only location, a folder where a file is wanted (or the
        reverse), or a suffix whose format cannot be written.
    """
    wanted = [spec for spec in outputs if spec.path is not None]
    resolved = {spec.flag: real_path(spec.path) for spec in wanted}
    sources = {flag: real_path(p) for flag, p in (inputs or {}).items() if p is not None}
    for spec in wanted:
        real = resolved[spec.flag]
        for flag, source in sources.items():
            if _claims(spec, real, source):
                raise OutputError(
                    f"{spec.flag} {spec.path} would overwrite the input {flag} {source}; "
                    "write the output elsewhere"
                )
        _check_location(spec, real)
    for i, first in enumerate(wanted):
        for second in wanted[i + 1 :]:
            a, b = resolved[first.flag], resolved[second.flag]
            if a == b or _claims(first, a, b) or _claims(second, b, a):
                raise OutputError(
                    f"{first.flag} {first.path} and {second.flag} {second.path} are the same "
                    "file; give each output its own path"
                )
    return resolved


def created_folders(
    paths: Sequence[Path | None], folders: Sequence[Path | None] = ()
) -> list[Path]:
    """Create, now, the folders that writing ``paths`` (files) and ``folders`` needs.

    Called right after :func:`prepare_outputs`, before the work: a folder that cannot be made
    (``/proc/new/x.csv``) fails here, and none of the others is left behind.

    Returns
    -------
    list of Path
        The folders made, outermost first (for the command to announce).

    Raises
    ------
    OutputError
        A folder that cannot be created.
    """
    missing: list[Path] = []
    for folder in [p.parent for p in paths if p is not None] + [f for f in folders if f]:
        for candidate in reversed((folder, *folder.parents)):
            if not candidate.exists() and candidate not in missing:
                missing.append(candidate)
    made: list[Path] = []
    for folder in missing:
        try:
            folder.mkdir()
        except FileExistsError:
            continue
        except OSError as err:
            _remove_empty(made)
            raise OutputError(
                f"cannot create folder {folder}: {err.strerror or err}; nothing was written"
            ) from None
        made.append(folder)
    _MADE.extend(made)
    return made


def _remove_empty(folders: Sequence[Path]) -> None:
    for folder in reversed(folders):
        with contextlib.suppress(OSError):
            folder.rmdir()  # only when still empty


def keep_created_folders() -> None:
    """Forget the folders ``created_folders`` made: the command succeeded."""
    _MADE.clear()


def discard_created_folders() -> None:
    """Remove the (still empty) folders ``created_folders`` made: the command failed."""
    _remove_empty(list(_MADE))
    _MADE.clear()
