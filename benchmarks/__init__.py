"""The documentation benchmark of a source checkout (not part of the wheel): see run.py."""
