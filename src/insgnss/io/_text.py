"""Internal helpers of the text readers: reading (gzipped) lines and line-numbered errors."""

from __future__ import annotations

import gzip
import os
from typing import Union

__all__ = [
    "read_lines",
    "line_error",
    "is_float",
]


PathLike = Union[str, "os.PathLike[str]"]


def read_lines(path: PathLike) -> tuple[str, list[str]]:
    """The file's name for messages and its lines (gzip detected by its magic bytes)."""
    name = os.fspath(path)
    with open(path, "rb") as fh:  # a missing file raises FileNotFoundError, as usual
        raw = fh.read()
    if raw[:2] == b"\x1f\x8b":
        try:
            raw = gzip.decompress(raw)
        except (OSError, EOFError) as exc:
            raise ValueError(f"{name}: not a readable gzip file ({exc})") from exc
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{name}: not a text file (byte {exc.start} is not UTF-8)") from exc
    return name, text.splitlines()


def line_error(name: str, lineno: int, message: str) -> ValueError:
    return ValueError(f"{name}, line {lineno}: {message}")


def is_float(x: str) -> bool:
    try:
        float(x)
    except ValueError:
        return False
    return True
