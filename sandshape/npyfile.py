""".npy and .npz headers read before any data: shapes, dtypes and sizes checked without loading.

``np.load`` trusts a file's header: a 1 kB ``.npy`` that declares 100000 x 100000 float64
asks for 80 GB before it notices the data is missing, and a few MB of ``.npz`` can hold a
member that inflates to gigabytes. :func:`array_headers` reads only the headers (for a zip,
each member's first bytes, decompressed on the fly), so the loaders can refuse such files in
milliseconds with one line naming the array, its declared size and the limit.
"""

from __future__ import annotations

import math
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: Most members of an .npz read (sandshape's own files have fewer than ten).
MAX_MEMBERS = 256

#: Longest .npy header read (NumPy itself writes at most a few hundred bytes; it refuses 10 kB).
MAX_HEADER_BYTES = 10_000


class ArrayHeaderError(ValueError):
    """A .npy or .npz whose header is damaged or promises data the file does not hold."""


@dataclass(frozen=True)
class ArrayHeader:
    """What one array's header declares.

    Parameters
    ----------
    name : str
        Member name in an .npz (without ``.npy``); ``""`` for a .npy file.
    shape : tuple of int
    dtype : numpy.dtype
    stored : int
        Bytes of data the file holds for it (an .npz member: its uncompressed size less the
        header).
    """

    name: str
    shape: tuple[int, ...]
    dtype: np.dtype
    stored: int

    @property
    def size(self) -> int:
        """Number of elements."""
        return math.prod(self.shape)

    @property
    def nbytes(self) -> int:
        """Bytes the data must take."""
        return self.size * self.dtype.itemsize


def _read_header(handle, name: str) -> tuple[tuple[int, ...], np.dtype, int]:
    """(shape, dtype, header length) of the .npy stream ``handle`` at its start."""
    try:
        version = np.lib.format.read_magic(handle)
        if version == (1, 0):
            shape, _, dtype = np.lib.format.read_array_header_1_0(
                handle, max_header_size=MAX_HEADER_BYTES
            )
        elif version in ((2, 0), (3, 0)):
            shape, _, dtype = np.lib.format.read_array_header_2_0(
                handle, max_header_size=MAX_HEADER_BYTES
            )
        else:
            raise ValueError(f"unknown .npy format version {version}")
    except (
        ValueError,
        SyntaxError,
        TypeError,
        OSError,
        EOFError,
        zipfile.BadZipFile,
        zlib.error,  # a damaged compressed member
    ) as err:
        what = f"member {name!r}" if name else "header"
        detail = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ArrayHeaderError(f"damaged .npy {what} ({detail})") from None
    return tuple(int(n) for n in shape), np.dtype(dtype), handle.tell()


def array_headers(path: str | Path) -> list[ArrayHeader]:
    """The header of a .npy file, or of every member of an .npz archive, without their data.

    Raises
    ------
    ArrayHeaderError
        A damaged header, or one declaring more data than the file (or zip member) holds.
    OSError
        The file cannot be read.
    """
    path = Path(path)
    with open(path, "rb") as handle:
        zipped = handle.read(2) == b"PK"
    if not zipped:
        with open(path, "rb") as handle:
            shape, dtype, start = _read_header(handle, "")
            stored = path.stat().st_size - start
        headers = [ArrayHeader("", shape, dtype, stored)]
    else:
        headers = []
        try:
            with zipfile.ZipFile(path) as archive:
                members = archive.infolist()
                if len(members) > MAX_MEMBERS:
                    raise ArrayHeaderError(
                        f"{len(members)} members in the archive, above the limit of {MAX_MEMBERS}"
                    )
                for info in members:
                    if not info.filename.endswith(".npy"):  # np.load would read it as bytes
                        raise ArrayHeaderError(f"member {info.filename!r} is not a NumPy array")
                    name = info.filename.removesuffix(".npy")
                    with archive.open(info) as member:
                        shape, dtype, start = _read_header(member, name)
                    headers.append(ArrayHeader(name, shape, dtype, info.file_size - start))
        except zipfile.BadZipFile as err:
            raise ArrayHeaderError(f"damaged zip archive ({err})") from None
    for header in headers:
        if not header.dtype.hasobject and header.nbytes > header.stored:
            what = f"member {header.name!r}" if header.name else "the array"
            raise ArrayHeaderError(
                f"{what} declares shape {header.shape} of {header.dtype} ({header.nbytes} bytes) "
                f"but the file holds only {max(header.stored, 0)} bytes of it (truncated or forged)"
            )
    return headers


def check_elements(headers: list[ArrayHeader], limit: int, what: str) -> None:
    """Raise ``ArrayHeaderError`` when an array declares more than ``limit`` elements."""
    for header in headers:
        if header.size > limit:
            name = f"member {header.name!r}" if header.name else what
            raise ArrayHeaderError(
                f"{name} declares shape {header.shape} ({header.size} values), above the limit "
                f"of {limit} values"
            )
