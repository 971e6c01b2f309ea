"""Runs a small sweep on a local Ray cluster and reports what happened as JSON (used by test/test_sweep.py,
which starts it inside a private network namespace). While the cluster is up it also records every TCP and
UDP socket of the namespace, so the test can check that Ray bound nothing but loopback."""

import json
import sys
import threading
import time
from pathlib import Path

from chute_mapper.sweep.engine import run_plan
from sweep_plans import failing_plan, small_plan


def sockets() -> list[str]:
    """Local addresses (hex, as /proc/net shows them) of every socket in this network namespace."""
    out = []
    for name in ("tcp", "tcp6", "udp", "udp6"):
        for line in Path(f"/proc/net/{name}").read_text().splitlines()[1:]:
            out.append(f"{name} {line.split()[1]}")
    return out


def main(root: str) -> int:
    root_p = Path(root)
    seen: set[str] = set()
    stop = threading.Event()

    def watch():
        while not stop.is_set():
            seen.update(sockets())
            time.sleep(0.2)

    t = threading.Thread(target=watch, daemon=True)
    t.start()
    lines: list[str] = []
    good = run_plan(small_plan(root_p / "ray"), "ray", say=lines.append)
    again = run_plan(small_plan(root_p / "ray"), "ray", say=lines.append)
    bad = run_plan(failing_plan(root_p / "ray_failing"), "ray", say=lines.append)
    stop.set()
    t.join()
    report = {"good": [r.__dict__ for r in good], "again": [r.__dict__ for r in again],
              "bad": [r.__dict__ for r in bad], "lines": lines, "sockets": sorted(seen)}
    (root_p / "ray_report.json").write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).parent))
    sys.exit(main(sys.argv[1]))
