"""`python -m renderer` and the `renderer` script: the command, with the cyclic garbage collector off
and freed memory kept in the process.

A command runs once and exits; its imports (NumPy, ModernGL) and its frame make many objects and
next to no reference cycles, so collecting them only costs time: 15-25 ms of a cold start here.
Memory is still freed by reference counting as usual. Python collects once more at exit, collector
off or not, walking every object again (about 30 ms of the default scene's cold start here); the
command freezes them when it returns (gc.freeze), and that last collection skips frozen objects.
The process is the command's own, so it also fixes glibc's malloc thresholds (renderer.heap): a
turntable's or a batch's frames then do not fault llvmpipe's buffers back in one by one.
"""
import gc
import sys


def run() -> int:
    gc.disable()
    from .heap import keep_freed_memory

    keep_freed_memory()
    from .cli import main

    try:
        return main()
    finally:
        gc.freeze()


if __name__ == "__main__":
    sys.exit(run())
