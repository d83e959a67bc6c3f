"""The leaderboard pipeline (issue 12): plan -> engine -> store -> stats -> report.

``tasks`` (task specs, scenario banks, objectives), ``plan`` (cells and the quick / default /
full plans), ``engine`` (serial, process pool, Dask; workers return results), ``store`` (SQLite,
the one writer), ``stats`` (scipy.stats, paired), ``report`` (CSV, markdown, figures), ``agents``
(``evaluate-agent``), ``cli`` (the two subcommands). A rerun is the same plan minus the cells
the store holds.
"""
