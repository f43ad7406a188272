"""Data sets of stress ratio against Bagnold number: the schema, reading a lab's file, validation.

A data set comes from a file (`load`: text or a spreadsheet), from arrays (`BagnoldData.from_arrays`)
or from a data frame (`BagnoldData.from_dataframe`), all through one validation; `as_data` takes
any of them. data/README.md's table is the schema: every column, its dimension, SI unit and range.
Every problem is kept, one line each, naming the file, the line (or sheet and row), the data row
and the column. pandas tokenises and pint converts units, each imported by the reading that needs
it, so that `import granjax` needs neither.
"""

from ._dataset import BagnoldData
from ._files import DELIMITERS, SPREADSHEETS, as_data, load
from ._schema import (COLUMN_RANGES, FLOW_COLUMNS, LABEL_COLUMNS, MIN_POINTS, NUMERIC_COLUMNS, PLAUSIBLE_RANGES,
                      SHOWN_PROBLEMS, SI_UNITS, STRESS_COLUMNS, DataError)

__all__ = ["COLUMN_RANGES", "DELIMITERS", "FLOW_COLUMNS", "LABEL_COLUMNS", "MIN_POINTS", "NUMERIC_COLUMNS",
           "PLAUSIBLE_RANGES", "SHOWN_PROBLEMS", "SI_UNITS", "SPREADSHEETS", "STRESS_COLUMNS", "BagnoldData",
           "DataError", "as_data", "load"]
