"""experiments: ties `optimizers` to `quad_att_env` tasks (tuning runs, benchmarks, the CLI)."""
