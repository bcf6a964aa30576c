"""`python -m renderer` and the `renderer` script: the command, with the cyclic garbage collector off.

A command runs once and exits; its imports (NumPy, ModernGL) and its frame make many objects and
next to no reference cycles, so collecting them only costs time: 15-25 ms of a cold start here.
Memory is still freed by reference counting as usual.
"""
import gc
import sys


def run() -> int:
    gc.disable()
    from .cli import main

    return main()


if __name__ == "__main__":
    sys.exit(run())
