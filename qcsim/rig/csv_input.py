"""The one reader of CSV files of numbers: the CSV road (`qcsim run --road csv`) and the measured
run of `qcsim identify --data`. Every refusal is one QcsimInputError naming FILE:LINE and the
column.

Checked:
  * UTF-8 text without NUL bytes; a leading byte-order mark (as spreadsheets write) is dropped,
    not read as part of the first name or number;
  * the header (required, or optional: then a first row where no cell is a number): distinct,
    non-empty column names;
  * every row as many cells as the header (or the first row); rows of blank cells are skipped;
  * every cell read as a number is a plain decimal number: an optional sign, ASCII digits, an
    optional fraction and exponent (`-1.5e-3`, `.5`, `2.`), spaces or tabs around it allowed, and
    finite. Python's float() would also take `1_0` (as 10), `infinity`, `nan`, `0x10`-like
    spellings of its own and digits of other scripts (`١` as 1): all refused here.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import pathlib
import re

import numpy as np

from qcsim.errors import QcsimInputError

# ASCII only: `[0-9]`, not `\d` (which matches every script's digits in a str pattern).
PLAIN_NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
NUMBER_RULE = "finite plain decimal numbers (digits, an optional sign, fraction and exponent: -1.5e-3)"
_SPACES = " \t"
_WORDS = {1: "one", 2: "two", 3: "three", 4: "four"}


def parse_number(text: str) -> float | None:
    """The value of `text` if it is a plain decimal number (module docstring) and finite, else None."""
    cell = text.strip(_SPACES)
    if not PLAIN_NUMBER.fullmatch(cell):
        return None
    value = float(cell)
    return value if math.isfinite(value) else None  # 1e999 matches the pattern and overflows


def number_problem(text: str) -> str:
    """Why `text` is not a number parse_number takes, in words for a message."""
    cell = text.strip(_SPACES)
    if not cell:
        return "an empty cell"
    if PLAIN_NUMBER.fullmatch(cell):
        return f"{cell!r}, beyond the largest finite number"
    try:
        if not math.isfinite(float(cell)):
            return f"{cell!r}, not a finite number"
    except ValueError:
        pass
    return repr(text)


@dataclasses.dataclass(frozen=True)
class CsvText:
    """A CSV file's cells, shape checked (module docstring); `numbers()` reads them as numbers."""

    path: pathlib.Path
    setting: str                 # the setting that named the file, for messages
    names: tuple | None          # the header's column names, or None (no header row)
    rows: list                   # each a list of cell texts, all of one length
    lines: list                  # the file's line number of each row

    @property
    def width(self) -> int:
        return len(self.names) if self.names is not None else (len(self.rows[0]) if self.rows else 0)

    def where(self, row: int) -> str:
        """FILE:LINE of row `row`."""
        return f"{self.path}:{self.lines[row]}"

    def column_name(self, index: int) -> str:
        return self.names[index] if self.names is not None else f"{index + 1}"

    def numbers(self, columns=None) -> np.ndarray:
        """(rows, columns) floats of the named `columns` (default all), every cell a plain number."""
        indexes = range(self.width) if columns is None else [self.names.index(c) for c in columns]
        out = np.empty((len(self.rows), len(indexes)))
        for i, row in enumerate(self.rows):
            for j, k in enumerate(indexes):
                value = parse_number(row[k])
                if value is None:
                    raise QcsimInputError(self.setting, self.where(i), f"{NUMBER_RULE}; column "
                                          f"{self.column_name(k)} holds {number_problem(row[k])}")
                out[i, j] = value
        return out

    def refuse(self, row: int, column: int, allowed: str):
        """A QcsimInputError for the cell at (row, column): `allowed` says what the column may hold."""
        return QcsimInputError(self.setting, self.where(row), f"{allowed} in column {self.column_name(column)} "
                                                              f"(got {self.rows[row][column].strip(_SPACES)})")


def read_csv(path, setting: str, expected: str, *, header: str, columns: int | None = None) -> CsvText:
    """The cells of the CSV file `path` (module docstring). `setting` names the file in messages,
    `expected` says what it holds ("t_s, w_m rows"); `header` is "required" or "optional";
    `columns`, if given, the number of cells every row must have."""
    path = pathlib.Path(path)
    if not path.is_file():
        raise QcsimInputError(setting, str(path), f"an existing CSV file ({expected})")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        raise QcsimInputError(setting, str(path), f"a CSV text file ({expected}); this one is not UTF-8 text") from None
    if "\0" in text:
        raise QcsimInputError(setting, str(path), f"a CSV text file ({expected}); this one holds NUL bytes")
    records = _records(path, setting, text.removeprefix("\ufeff"))
    names, header_line = None, 0
    if records and (header == "required" or not any(parse_number(cell) is not None for cell in records[0][1])):
        header_line, cells = records.pop(0)
        names = _header_names(path, setting, header_line, cells)
    width = len(names) if names is not None else (len(records[0][1]) if records else 0)
    for line, cells in ([(header_line, names)] if names is not None else []) + records:
        if columns is not None and len(cells) != columns:
            raise QcsimInputError(setting, f"{path}:{line}", f"{_WORDS.get(columns, columns)} columns per row "
                                                             f"({expected}; this row has {len(cells)})")
    for line, cells in records:
        if len(cells) != width:
            raise QcsimInputError(setting, f"{path}:{line}", f"{width} cells in every row, as "
                                  f"{'the header has' if names is not None else 'the first row has'} "
                                  f"(this row has {len(cells)})")
    return CsvText(path, setting, names, [cells for _, cells in records], [line for line, _ in records])


def _records(path, setting, text) -> list:
    """(line number, cells) of each row that is not blank."""
    reader = csv.reader(io.StringIO(text, newline=""))
    records = []
    try:
        for cells in reader:
            if any(cell.strip(_SPACES) for cell in cells):
                records.append((reader.line_num, cells))
    except csv.Error as e:
        raise QcsimInputError(setting, f"{path}:{reader.line_num}", f"CSV the csv module reads ({e})") from None
    return records


def _header_names(path, setting, line, cells) -> tuple:
    names = tuple(cell.strip(_SPACES) for cell in cells)
    if any(not name for name in names):
        raise QcsimInputError(setting, f"{path}:{line}", f"a header of column names, none empty "
                                                         f"(column {names.index('') + 1} is)")
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise QcsimInputError(setting, f"{path}:{line}", f"a header naming each column once "
                                                         f"({', '.join(repeated)} more than once)")
    return names
