"""What the process-level tests share: a node of the test process spun in a background thread, and a poll."""

from __future__ import annotations

import contextlib
import threading
import time


@contextlib.contextmanager
def spun_node(name: str):
    """An rclpy node named ``name``, spun in a background thread until the block ends (rclpy is shut down after)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    rclpy.init()
    node = rclpy.create_node(name)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            ex.spin_once(timeout_sec=0.05)

    th = threading.Thread(target=spin, daemon=True)
    th.start()
    try:
        yield node
    finally:
        stop.set()
        th.join(2)
        ex.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown()


def wait_until(cond, timeout, what):
    """Poll ``cond`` every 20 ms; TimeoutError naming ``what`` after ``timeout`` seconds."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return
        time.sleep(0.02)
    raise TimeoutError(f"timed out after {timeout} s waiting for {what}")
