"""The documentation benchmark of a source checkout (not part of the wheel).

`python benchmarks/run.py [--quick] --output FILE` measures this machine and writes
docs/benchmarks.md's tables where it is told; the floor (floor.py) shares no code with the
renderer.
"""
