"""Run a command inside a private network namespace that has only loopback, so nothing it starts (a local
Ray cluster, DDS) can use this machine's outside address.

    .venv/bin/python launch_scripts/private_netns.py -- CMD [ARGS...]

It needs ``unshare`` (util-linux) and ``ip`` (iproute2) and the right to make a network namespace (root, as on
the project's machines and CI). Where that is not available it says so and runs the command as it is: a user
of a real cluster does not need it (``--ray-address`` joins the cluster). ``make report`` and ``make ablation``
go through it. Measured facts behind it: ../shared/notes/ray.md.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

MARK = "CHUTE_MAPPER_PRIVATE_NETNS"  # set inside, so a nested call does not unshare again


def available() -> bool:
    if not (shutil.which("unshare") and shutil.which("ip")):
        return False
    try:
        probe = subprocess.run(["unshare", "-n", "ip", "link", "set", "lo", "up"], capture_output=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return False
    return probe.returncode == 0


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if args[:1] == ["--"]:
        args = args[1:]
    if not args:
        print("usage: private_netns.py -- CMD [ARGS...]", file=sys.stderr)
        return 2
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0")
    if env.get(MARK) == "1":
        os.execvpe(args[0], args, env)
    if not available():
        print("private_netns: no private network namespace here (needs unshare, ip and root); running directly",
              file=sys.stderr, flush=True)
        os.execvpe(args[0], args, env)
    print("private_netns: running inside a private network namespace (loopback only)", file=sys.stderr, flush=True)
    env[MARK] = "1"
    os.execvpe("unshare", ["unshare", "-n", "sh", "-c", 'ip link set lo up && exec "$@"', "sh", *args], env)
    return 0  # not reached


if __name__ == "__main__":
    sys.exit(main())
