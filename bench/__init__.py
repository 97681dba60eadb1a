"""warp-paper benchmarks: run ``python -m bench --help``. Never part of the test suite."""
