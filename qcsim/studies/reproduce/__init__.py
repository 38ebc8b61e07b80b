"""`qcsim reproduce`: the paper's Tables 1-2 and Figures 2-7 beside the paper's own, and a report.

spec (what is produced), run (the orchestration), tables, claims (the verdicts), report.
"""

from qcsim.studies.reproduce.claims import MUCH_BETTER, observer_phase, verdicts
from qcsim.studies.reproduce.run import reproduce
from qcsim.studies.reproduce.spec import OUTPUT_NAMES, PRINTED_VARIANTS, ROADS
from qcsim.studies.reproduce.tables import table_rows, tables_markdown

__all__ = ["MUCH_BETTER", "OUTPUT_NAMES", "PRINTED_VARIANTS", "ROADS", "observer_phase", "reproduce", "table_rows",
           "tables_markdown", "verdicts"]
