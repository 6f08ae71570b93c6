"""Multiruns: one job's bookkeeping, the sweep table, the comparison report, the Hydra callback."""
