"""Reading a text input the one way: UTF-8, a byte-order mark accepted and stripped.

Every CSV and TOML input of the project (configs, grids, waveforms, B-H curves, force data,
release records) goes through :func:`read_text`, so that a file in another encoding ends in one
line naming the file and the byte that is not UTF-8 instead of a traceback or a misleading header.
"""

from __future__ import annotations

__all__ = ["TextFileError", "read_text", "TEXT_INPUT_MAX_BYTES"]

#: The largest text input read: 64 MiB, about 2.3 million rows of force data, which ``validate`` compares in
#: 1.5 GB and 37 s.  A config, a grid, a B-H curve, bench force data or a release record is far smaller; a
#: larger file is refused before it is read, so that a wrong file (a whole oscilloscope dump, a 10^7-row
#: export) cannot exhaust the memory.
TEXT_INPUT_MAX_BYTES = 64 * 2**20


class TextFileError(ValueError):
    """A text file that cannot be read or is not UTF-8 (one line naming the file)."""


def read_text(path: str, what: str = "file", max_bytes: int = TEXT_INPUT_MAX_BYTES) -> str:
    """Return the content of ``path`` decoded as UTF-8 (BOM stripped, newlines as written).

    Raises :class:`TextFileError` with ``what`` and the path when the file cannot be read, is larger than
    ``max_bytes`` or is not UTF-8.
    """
    try:
        with open(path, "rb") as fh:
            data = fh.read(max_bytes + 1)  # never more: a huge file (or a pipe that does not end) stops here
    except OSError as exc:
        raise TextFileError(f"{what} {path}: cannot read ({exc.strerror or exc})") from None
    if len(data) > max_bytes:
        raise TextFileError(f"{what} {path}: larger than the {max_bytes / 2**20:.0f} MiB limit for a text input "
                            "(decimate or split it)")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise TextFileError(f"{what} {path}: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start}); "
                            "save it as UTF-8") from None
    if "\x00" in text:
        raise TextFileError(f"{what} {path}: contains NUL bytes (a binary file, not text)")
    return text
