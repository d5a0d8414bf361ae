"""The benchmarks: one script per measurement, each runnable as ``python bench/NAME.py`` or ``python -m bench.NAME``.

``common`` holds what they share (machine record, JSON, plots, merging); ``pk_baseline`` and
``pyroki_baseline`` are the external baselines. Benchmarks never run inside the tests' timing: the tests
import these modules only to check their output's form on the CPU.
"""
