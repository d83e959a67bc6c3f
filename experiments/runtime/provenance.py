"""Where a result came from: the code's version and git commit, the libraries, the machine."""
from experiments.leaderboard.store import provenance  # noqa: F401 (moves here with the store)
