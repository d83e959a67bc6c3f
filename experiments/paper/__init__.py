"""`quadatt paper`: the paper's Cases 1-3 rerun on the leaderboard's pipeline, with verdicts."""
