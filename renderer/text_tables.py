"""The lines of a text mesh file (OBJ, OFF, ASCII PLY and STL) and the numbers on them, read with
NumPy on the file's bytes: lines are offsets, never one Python object each, and the numbers of
many lines are converted at once. Counts are checked before anything is split (limits.py). And
the polygons of those tables (and of binary PLY) as fans of triangles.
"""
from __future__ import annotations

import numpy as np

from . import limits
from .inputs import MeshFileError

_SPACE, _NEWLINE = 32, 10


class Lines:
    """A text file's lines: `starts`, `ends` (int64 byte offsets, the newline excluded) and `words`
    (the whitespace-separated words on each). Carriage returns and tabs count as spaces; lines
    with leading spaces are read as if they had none. MeshFileError beyond MAX_TEXT_LINES lines or
    a line longer than MAX_TEXT_LINE_BYTES, checked before any line is split."""

    def __init__(self, data: bytes, kind: str):
        if b"\r" in data or b"\t" in data or b"\f" in data or b"\v" in data:
            data = data.replace(b"\r\n", b"\n").translate(_AS_SPACE)
        if not data.endswith(b"\n"):
            data += b"\n"
        count = data.count(b"\n")
        if count > limits.MAX_TEXT_LINES:
            raise MeshFileError(f"has {count} lines, more than the limit of {limits.MAX_TEXT_LINES} lines of a text "
                                f"{kind} file (MAX_TEXT_LINES)")
        self.data = data
        self.bytes = np.frombuffer(data, np.uint8)
        # int32 offsets (a text mesh file is at most MAX_MESH_FILE_BYTES): half the memory of 16.7 million lines
        self.ends = np.flatnonzero(self.bytes == _NEWLINE).astype(np.int32)
        self.starts = np.empty_like(self.ends)
        self.starts[0] = 0
        self.starts[1:] = self.ends[:-1] + 1
        longest = int((self.ends - self.starts).max(initial=0))
        if longest > limits.MAX_TEXT_LINE_BYTES:
            line = int(np.argmax(self.ends - self.starts)) + 1
            raise MeshFileError(f"line {line}: {longest} bytes, more than the limit of {limits.MAX_TEXT_LINE_BYTES} "
                                f"bytes a line (MAX_TEXT_LINE_BYTES)")
        blank = self.bytes <= _SPACE                        # spaces, newlines and control bytes
        starts_word = np.empty_like(blank)
        starts_word[0] = not blank[0]
        np.greater(blank[:-1], blank[1:], out=starts_word[1:])
        # Each line's bytes with its newline: consecutive, never empty segments.
        self.words = np.add.reduceat(starts_word.view(np.uint8), self.starts, dtype=np.int32)
        if (self.bytes[self.starts] == _SPACE).any():        # indented lines start at their first word
            first = np.flatnonzero(starts_word)
            at = np.searchsorted(first, self.starts)
            found = first[np.minimum(at, len(first) - 1)] if len(first) else self.ends
            self.starts = np.where(at < len(first), np.minimum(found, self.ends), self.ends)
        self._heads: dict[int, np.ndarray] = {}

    def __len__(self) -> int:
        return len(self.ends)

    def head(self, k: int) -> np.ndarray:
        """(lines,) uint8: the k-th byte of each line (a newline or space past its end)."""
        if k not in self._heads:
            self._heads[k] = self.bytes[np.minimum(self.starts + k, len(self.bytes) - 1)]
        return self._heads[k]

    def starting(self, word: bytes) -> np.ndarray:
        """(lines,) bool: the lines whose first word is `word`."""
        chosen = np.ones(len(self), dtype=bool)
        for k, byte in enumerate(word + b" "):
            head = self.head(k)
            chosen &= (head == byte) | ((head == _NEWLINE) if byte == _SPACE else False)
        return chosen

    def line(self, index: int) -> bytes:
        return self.data[self.starts[index]:self.ends[index]]

    def text(self, chosen: np.ndarray, keyword: bytes = b"") -> bytes:
        """The chosen lines (indices, ascending) joined by newlines, their first word `keyword`
        blanked where given (so only the numbers are left): one slice per run of consecutive lines,
        no Python object per line."""
        if not len(chosen):
            return b""
        breaks = np.flatnonzero(np.diff(chosen) != 1)
        firsts = np.concatenate([[0], breaks + 1])
        lasts = np.concatenate([breaks, [len(chosen) - 1]])
        data, starts, ends = self.data, self.starts, self.ends
        text = b"".join([data[starts[chosen[a]]:ends[chosen[b]] + 1] for a, b in zip(firsts.tolist(), lasts.tolist())])
        # Every chosen line starts with the keyword, and no number contains its letters.
        return text.replace(keyword, b" " * len(keyword)) if keyword else text

    def numbers(self, chosen: np.ndarray, keyword: bytes = b"", dtype=np.float64) -> np.ndarray:
        """The numbers on the chosen lines after their first word `keyword`, flat; MeshFileError
        naming the first line with a word that is not a number (never quoting it)."""
        text = self.text(chosen, keyword)
        values = ints(text) if dtype == np.int64 else None
        if values is not None:
            return values
        try:
            return _parsed(text, dtype)
        except (ValueError, OverflowError):
            for index in chosen.tolist():
                try:
                    np.array(self.line(index).replace(keyword, b"", 1).split(), dtype=dtype)
                except (ValueError, OverflowError):
                    kind = "an integer" if dtype == np.int64 else "a number"
                    raise MeshFileError(f"line {index + 1}: a word that is not {kind}") from None
            raise MeshFileError("has a number that cannot be read")


_CHUNK = 1 << 18              # bytes of text whose words are split at once


def _parsed(text: bytes, dtype) -> np.ndarray:
    """np.array(text.split(), dtype), a quarter of a MiB of text at a time: the Python object of
    every word lives only while its piece is converted, so the first frame does not touch (and
    fault in) tens of MB for the words of a large file."""
    if len(text) <= _CHUNK:
        return np.array(text.split(), dtype=dtype)
    pieces, start = [], 0
    while start < len(text):
        end = text.find(b"\n", start + _CHUNK)
        end = len(text) if end < 0 else end + 1
        pieces.append(np.array(text[start:end].split(), dtype=dtype))
        start = end
    return np.concatenate(pieces)


_AS_SPACE = bytes.maketrans(b"\r\t\f\v", b"    ")
_DIGIT_OR_SIGN = bytearray(b"\xff" * 256)       # as int8: 1 digit, 2 sign, 0 blank, -1 anything else
_DIGIT_OR_SIGN[ord("0"):ord("9") + 1] = b"\x01" * 10
_DIGIT_OR_SIGN[ord("-")] = _DIGIT_OR_SIGN[ord("+")] = 2
_DIGIT_OR_SIGN[_SPACE] = _DIGIT_OR_SIGN[_NEWLINE] = 0
_DIGIT_OR_SIGN = bytes(_DIGIT_OR_SIGN)


def ints(text: bytes) -> np.ndarray | None:
    """The whitespace-separated integers of `text` as int64, converted with NumPy alone (np.fromstring
    where every word is unsigned, else digit column by digit column from the right: some three
    times faster than int() per word); None if a word is not `[+-]digits` of at most 18 digits
    (the caller then reports it)."""
    if text.strip() and not text.translate(None, _UNSIGNED):
        # Unsigned words alone (most face lists): C's strtoll reads every one (np.fromstring, its
        # text mode), about twice as fast as the digit columns below, which take a value of 10^18
        # or more (and refuse it).
        values = np.fromstring(text, dtype=np.int64, sep=" ")
        if values.max() < 10 ** 18:
            return values
    text = b" " + text                                   # a blank before the first word
    array = np.frombuffer(text, np.uint8)
    # bytes.translate looks the table up without np.take's intp copy of the indices (8 bytes a byte)
    kind = np.frombuffer(text.translate(_DIGIT_OR_SIGN), np.int8)
    if (kind < 0).any():
        return None
    digit = kind == 1
    edges = np.flatnonzero(digit[1:] != digit[:-1]) + 1
    if digit[-1]:
        edges = np.concatenate([edges, [len(digit)]])
    starts, ends = edges[0::2], edges[1::2]
    lengths = ends - starts
    if len(lengths) and lengths.max() > 18:
        return None
    signs = np.flatnonzero(kind == 2)
    if len(signs):
        if (kind[signs - 1] != 0).any() or signs[-1] == len(kind) - 1 or (kind[signs + 1] != 1).any():
            return None                      # a sign only at a word's start, right before digits
    values = np.zeros(len(starts), dtype=np.int64)
    digits = np.frombuffer(text.translate(_DIGIT_VALUE), np.uint8)
    floor = starts - 1                        # the blank (or sign) before each word: value 0
    for k in range(int(lengths.max(initial=0))):
        values += np.take(digits, np.maximum(ends - 1 - k, floor)).astype(np.int64) * (10 ** k)
    if len(signs):
        negative = np.zeros(len(array), dtype=bool)
        negative[signs[array[signs] == ord("-")] + 1] = True
        values[negative[starts]] *= -1
    return values


_UNSIGNED = b"0123456789 \n"                     # the bytes of unsigned words and their separators
_DIGIT_VALUE = bytes(ord("0")) + bytes(range(10)) + bytes(255 - ord("9"))     # a digit's byte to its value, others to 0


def fans(counts: np.ndarray) -> np.ndarray:
    """(T, 3) int64 corner indices of polygons with `counts` corners each (in order, flat), as
    fans from each one's first corner; MeshFileError beyond MAX_TRIANGLES."""
    counts = np.asarray(counts, dtype=np.int64)
    triangles = int((counts - 2).sum())
    if triangles > limits.MAX_TRIANGLES:
        raise MeshFileError(f"has {triangles} triangles, more than the limit of {limits.MAX_TRIANGLES} (MAX_TRIANGLES)")
    offsets = np.cumsum(counts) - counts
    if len(counts) and counts.min() == counts.max() == 3:
        return np.arange(3 * len(counts), dtype=np.int64).reshape(-1, 3)
    face = np.repeat(np.arange(len(counts)), counts - 2)
    k = np.arange(triangles) - np.repeat(np.cumsum(counts - 2) - (counts - 2), counts - 2)
    base = offsets[face]
    return np.stack([base, base + k + 1, base + k + 2], axis=1)
