"""The documentation benchmark of a source checkout (not part of the wheel): `python
benchmarks/run.py [--quick] --output FILE`; the floor (floor.py) shares no code with the renderer."""
