"""Data sets of stress ratio against Bagnold number: the schema, reading a lab's file, validation.

A data set comes from a file (`load`: text, or a spreadsheet), from arrays
(`BagnoldData.from_arrays`) or from a data frame (`BagnoldData.from_dataframe`); all go
through one validation, and `as_data` takes any of them (what `granjax.fit.fit` and
`granjax.posterior.sample` are given). The schema, every column with its dimension, SI
unit and range, and how a lab's file maps onto it, is data/README.md's table.

Validation is eager and complete: every problem is kept, one line each, naming the file,
the line (or the sheet and row), the data row and the column; the message of the
`DataError` shows the first `SHOWN_PROBLEMS` of them. pandas tokenises (`pandas.read_csv`,
`pandas.read_excel`) and pint converts units, each imported by the reading that needs it,
so that `import granjax` needs neither.
"""

from ._dataset import BagnoldData
from ._files import DELIMITERS, SPREADSHEETS, as_data, load
from ._schema import (
    COLUMN_RANGES, FLOW_COLUMNS, LABEL_COLUMNS, MIN_POINTS, NUMERIC_COLUMNS, PLAUSIBLE_RANGES, SHOWN_PROBLEMS,
    SI_UNITS, STRESS_COLUMNS, DataError,
)

__all__ = [
    "COLUMN_RANGES", "DELIMITERS", "FLOW_COLUMNS", "LABEL_COLUMNS", "MIN_POINTS", "NUMERIC_COLUMNS",
    "PLAUSIBLE_RANGES", "SHOWN_PROBLEMS", "SI_UNITS", "SPREADSHEETS", "STRESS_COLUMNS", "BagnoldData", "DataError",
    "as_data", "load",
]
