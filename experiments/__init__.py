"""Runnable studies built on the workbench API: benchmarks (`bench.py` + `bench_*.py`), the
real-recordings experiment (`realdata.py`) and the paper's results (`paper.py`)."""
