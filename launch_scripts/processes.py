"""Start, watch and stop the project's ROS processes.

Every process gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (DDS never leaves loopback), a
``ROS_LOG_DIR`` inside the run's own folder, the Fast DDS profile next to this file, and the ROS domain
it is given (tests pick a random one in 1-101). Nodes print ``READY ...`` on stdout when they are set
up; ``wait_ready`` waits for that line.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
BIN = Path(sys.executable).parent
PROFILE = HERE / "fastdds_profile.xml"


def random_domain() -> int:
    return random.SystemRandom().randint(1, 101)


def ros_env(domain_id: int, log_dir: Path, base: dict | None = None) -> dict[str, str]:
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_LOG_DIR"] = str(log_dir)
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(PROFILE)
    env["PYTHONUNBUFFERED"] = "1"
    # a child inheriting the wheels' "already bootstrapped" flag without their library path cannot load rcl
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    log_dir.mkdir(parents=True, exist_ok=True)
    return env


ROS_KEYS = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID", "ROS_LOG_DIR", "FASTRTPS_DEFAULT_PROFILES_FILE")


def adopt_ros_env(env: dict[str, str]) -> None:
    """Give this process the children's ROS settings, for an rclpy node of its own (before ``import rclpy``)."""
    os.environ.update({k: env[k] for k in ROS_KEYS})


class NodeProcess:
    """One node process; its stdout and stderr go to ``<run_dir>/<name>.log``."""

    def __init__(self, name: str, argv: list[str], env: dict[str, str], run_dir: Path):
        self.name = name
        self.argv = argv
        self.log_path = run_dir / f"{name}.log"
        self._log = open(self.log_path, "ab")
        self.proc = subprocess.Popen(argv, env=env, stdout=self._log, stderr=subprocess.STDOUT, cwd=ROOT,
                                     start_new_session=True)

    @staticmethod
    def node(name: str, executable: str, params: dict | None, env: dict[str, str], run_dir: Path,
             params_file: Path | None = None) -> "NodeProcess":
        argv = [str(BIN / executable), "--ros-args"]
        if params_file is not None:
            argv += ["--params-file", str(params_file)]  # before -p: a -p given earlier would lose to the file
        for k, v in (params or {}).items():
            argv += ["-p", f"{k}:={_param(v)}"]
        return NodeProcess(name, argv, env, run_dir)

    def output(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def wait_ready(self, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if "READY" in self.output():
                return
            if self.proc.poll() is not None:
                raise RuntimeError(
                    f"{self.name} exited with status {self.proc.returncode} before it was ready:\n{self.tail()}")
            time.sleep(0.05)
        raise TimeoutError(f"{self.name} was not ready within {timeout:.0f} s:\n{self.tail()}")

    def tail(self, lines: int = 15) -> str:
        return "\n".join(self.output().splitlines()[-lines:])

    @property
    def returncode(self) -> int | None:
        return self.proc.poll()

    def stop(self, timeout: float = 10.0) -> int:
        """SIGINT, then SIGKILL if it does not exit in time; returns the exit status."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        return self.proc.returncode

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def _param(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(_param(x) if not isinstance(x, str) else f"'{x}'" for x in v) + "]"
    return str(v)
