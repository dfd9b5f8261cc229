"""Benchmarks that print tables (design.md, Tests): ratios measured side by side in one run."""
