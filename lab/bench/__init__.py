"""Benchmarks: commands that print figures (``companion bench NAME``), never timed tests.

Each module here defines ``register(bench_subparsers)`` adding ``companion bench <name>``.
"""
