"""The experiment store: SQLite, one writer, typed rows, versioned schema (the model: Optuna's
``storages/_rdb``).

- :mod:`.schema`: the tables and columns, :data:`SCHEMA_VERSION` and the migrations;
- :mod:`.rows`: one frozen dataclass per table (:class:`RunRow`, :class:`PolicyRow`,
  :class:`RefRow`, :class:`BlockRow`, :class:`PlanRunRow`), read by attribute;
- :mod:`.storage`: the :class:`Store` (the only module with SQL);
- :mod:`.lock`: the coordinator's ``flock`` and heartbeat;
- :mod:`.recognize`: a file recognised before anything is written;
- :mod:`.errors`: :class:`StoreError`, :class:`StoreBusy`, :func:`write_error`.
"""
from .errors import StoreBusy, StoreError, write_error
from .rows import BlockRow, PlanRunRow, PolicyRow, RefRow, RunRow
from .schema import APPLICATION_ID, SCHEMA_VERSION, VOLATILE
from .storage import Store, inspect, run_row, using

__all__ = ["APPLICATION_ID", "SCHEMA_VERSION", "VOLATILE", "BlockRow", "PlanRunRow", "PolicyRow",
           "RefRow",
           "RunRow", "Store", "StoreBusy", "StoreError", "inspect", "run_row", "using",
           "write_error"]
