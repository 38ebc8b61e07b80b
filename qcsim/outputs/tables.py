"""Tables written as files other than CSV: a sweep's results.csv as Parquet."""

from __future__ import annotations


def write_parquet(results_csv, path) -> None:
    """The rows of a CSV file (a sweep's results.csv) as a Parquet file at `path` (pyarrow infers the
    column types)."""
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    pq.write_table(pacsv.read_csv(results_csv), path)
