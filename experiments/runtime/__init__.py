"""The experiment runtime: where jobs run, how results are stored (used by every command that
runs experiments; imports none of them)."""
