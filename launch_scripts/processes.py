"""Start, watch and stop the project's ROS processes.

Every process gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (DDS never leaves loopback), Fast DDS with the
project's profile (``chute_mapper/config/fastdds_localhost.xml``: UDP bound to 127.0.0.1 only, shared memory;
``chute_mapper.ros.dds.localhost_env``), a ``ROS_LOG_DIR`` inside the run's own folder, and the ROS domain
it is given (``choose_domain``: ``--domain``, else ``ROS_DOMAIN_ID`` when set, else a random one in 1-101;
tests set their own random one). Nodes print ``READY ...`` on stdout when they are set up; ``wait_ready``
waits for that line; ``respawn`` starts a dead node again with the same arguments (or changed parameters).
``LogRelay`` shows the nodes' warnings and errors on the launcher's console.

Node executables are found by ``find_executable``: next to the interpreter (the project's venv, where pip puts
console scripts), else in ``<prefix>/lib/chute_mapper`` of the package's install prefix in the ament index (a colcon
workspace), else on ``PATH``.
"""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from chute_mapper.ros.dds import ENV_KEYS, localhost_env

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
BIN = Path(sys.executable).parent  # where pip puts the package's console scripts (the project's venv)
PACKAGE = "chute_mapper"  # the ROS package: colcon installs its executables in <prefix>/lib/chute_mapper


class ExecutableNotFoundError(FileNotFoundError):
    """A node executable is in none of the places ``find_executable`` looks; the message names each of them."""


def ament_lib_dir(package: str = PACKAGE) -> tuple[Path | None, str]:
    """``<prefix>/lib/<package>`` for the package's install prefix in the ament index (``AMENT_PREFIX_PATH``, as
    a sourced colcon workspace sets it), or None and the reason it is not known."""
    try:
        from ament_index_python.packages import get_package_prefix
    except ImportError:
        return None, "ament_index_python is not importable"
    try:
        return Path(get_package_prefix(package)) / "lib" / package, ""
    except (KeyError, OSError, ValueError) as exc:  # not registered (a KeyError); AMENT_PREFIX_PATH unset (OSError)
        return None, f"{package} is not in the ament index: {exc.args[0] if exc.args else exc}"


def _runnable(path: Path) -> bool:
    return path.is_file() and os.access(path, os.X_OK)


def find_executable(name: str, path: str | None = None) -> Path:
    """The node executable (or ``chute-mapper``) ``name``, looked for in this order:

    1. next to the Python interpreter (``BIN``: the project's venv, where ``pip install`` puts console scripts);
    2. ``<prefix>/lib/chute_mapper``, the prefix being the package's in the ament index (a colcon workspace:
       ``colcon build`` installs the executables there, ``source install/setup.bash`` registers the prefix);
    3. ``PATH`` (``path``, else the environment's).

    ExecutableNotFoundError, naming every place looked at, when it is in none."""
    looked = []
    here = BIN / name
    if _runnable(here):
        return here
    looked.append(f"next to the interpreter ({here})")
    lib, why = ament_lib_dir()
    if lib is not None:
        if _runnable(lib / name):
            return lib / name
        looked.append(f"in the package's prefix in the ament index ({lib / name})")
    else:
        looked.append(f"in <prefix>/lib/{PACKAGE} ({why})")
    search = os.environ.get("PATH", os.defpath) if path is None else path
    found = shutil.which(name, path=search)
    if found:
        return Path(found)
    looked.append(f"on PATH ({search})")
    raise ExecutableNotFoundError(
        f"executable {name!r} not found: looked " + "; ".join(looked) + ". Install the package: `make venv` "
        "(pip install -e .), or `colcon build` in a workspace and `source install/setup.bash`")


DOMAIN_IDS = range(0, 233)  # Fast DDS: 233 and above fail ("port number is too high")


def random_domain() -> int:
    return random.SystemRandom().randint(1, 101)


def choose_domain(given: int | None = None, environ: dict | None = None) -> int:
    """The ROS domain of a run: the one given (``--domain``), else ``ROS_DOMAIN_ID`` when it is set, else a
    random one in 1-101. ValueError, naming the value, when it is not a domain id."""
    env = os.environ if environ is None else environ
    if given is None and env.get("ROS_DOMAIN_ID", "").strip():
        text = env["ROS_DOMAIN_ID"].strip()
        try:
            given = int(text)
        except ValueError:
            raise ValueError(f"ROS_DOMAIN_ID={text!r} is not a domain id (an integer in 0-232)") from None
        where = f"ROS_DOMAIN_ID={text}"
    else:
        where = f"domain {given}"
    if given is None:
        return random_domain()
    if given not in DOMAIN_IDS:
        raise ValueError(f"{where} is out of range: ROS domain ids are 0-232 (1-101 avoid the ephemeral ports)")
    return given


def ros_env(domain_id: int, log_dir: Path, base: dict | None = None) -> dict[str, str]:
    env = dict(os.environ if base is None else base)
    localhost_env(env)  # discovery on localhost, Fast DDS bound to 127.0.0.1
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_LOG_DIR"] = str(log_dir)
    env["PYTHONUNBUFFERED"] = "1"
    # a child inheriting the wheels' "already bootstrapped" flag without their library path cannot load rcl
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    log_dir.mkdir(parents=True, exist_ok=True)
    return env


ROS_KEYS = ("ROS_DOMAIN_ID", "ROS_LOG_DIR", *ENV_KEYS)


def adopt_ros_env(env: dict[str, str]) -> None:
    """Give this process the children's ROS settings, for an rclpy node of its own (before ``import rclpy``)."""
    os.environ.update({k: env[k] for k in ROS_KEYS})


def node_argv(executable: str, params: dict | None, params_file: Path | None = None,
              namespace: str | None = None) -> list[str]:
    """A node executable with ``--ros-args``: ``namespace`` (``-r __ns:=/site1``: the node and its relative
    topics move there), then the params file, then each parameter as ``-p``."""
    argv = [str(find_executable(executable)), "--ros-args"]
    if namespace is not None:
        argv += ["-r", f"__ns:={namespace}"]
    if params_file is not None:
        argv += ["--params-file", str(params_file)]  # before -p: a -p given earlier would lose to the file
    for k, v in (params or {}).items():
        argv += ["-p", f"{k}:={_param(v)}"]
    return argv


class NodeProcess:
    """One node process; its stdout and stderr go to ``<run_dir>/<name>.log`` (a restart appends to it)."""

    def __init__(self, name: str, argv: list[str], env: dict[str, str], run_dir: Path):
        self.name = name
        self.argv = argv
        self.env = env
        self.log_path = run_dir / f"{name}.log"
        self._log = open(self.log_path, "ab")
        self.spec: tuple | None = None  # (executable, params, params_file, namespace) of a node started by node()
        self.starts = 0
        self._start()

    def _start(self) -> None:
        self.log_start = self.log_path.stat().st_size  # where this start's output begins in the (appended) log
        self.proc = subprocess.Popen(self.argv, env=self.env, stdout=self._log, stderr=subprocess.STDOUT, cwd=ROOT,
                                     start_new_session=True)
        self.starts += 1

    @staticmethod
    def node(name: str, executable: str, params: dict | None, env: dict[str, str], run_dir: Path,
             params_file: Path | None = None, namespace: str | None = None) -> "NodeProcess":
        """A node executable with ``--ros-args`` (``node_argv``)."""
        proc = NodeProcess(name, node_argv(executable, params, params_file, namespace), env, run_dir)
        proc.spec = (executable, dict(params or {}), params_file, namespace)
        return proc

    def respawn(self, **params) -> None:
        """Start the exited process again with the same arguments; a node started by ``node`` may take changed
        parameters (``respawn(output="bag_1")``). Its output goes on in the same log."""
        if self.proc.poll() is None:
            raise RuntimeError(f"{self.name} is still running (pid {self.proc.pid}): it cannot be started again")
        if params:
            if self.spec is None:
                raise ValueError(f"{self.name} was not started as a node: its parameters cannot be changed")
            executable, old, params_file, namespace = self.spec
            self.spec = (executable, {**old, **params}, params_file, namespace)
            self.argv = node_argv(*self.spec)
        self._start()

    @property
    def pid(self) -> int:
        return self.proc.pid

    def output(self) -> str:
        """What the current start of the process has written (an earlier start's output is before it)."""
        try:
            with open(self.log_path, "rb") as f:
                f.seek(self.log_start)
                return f.read().decode(errors="replace")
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


SEVERE = ("[WARN]", "[ERROR]", "[FATAL]")  # rcutils' console format: [SEVERITY] [time] [node]: message


def notable(line: str) -> bool:
    """A node's output line the launcher shows on its console: a ROS log line at WARN, ERROR or FATAL, or a
    node's one-line error (``mapper_node: error: ...``)."""
    return line.startswith(SEVERE) or ": error: " in line


class LogRelay:
    """Shows, on the launcher's console, each node's warnings and errors (``notable`` lines of its log) with
    the process name first; after ``limit`` lines of one process, one line says the rest are in its log."""

    def __init__(self, procs: list[NodeProcess], out, limit: int = 20, period_s: float = 0.2):
        self.procs, self.out, self.limit, self.period_s = procs, out, limit, period_s
        self.offsets: dict[int, int] = {}
        self.shown: dict[int, int] = {}
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None

    def poll(self) -> None:
        with self._lock:
            for p in list(self.procs):
                for line in self._new_lines(p):
                    if notable(line):
                        self._show(p, line)

    def _new_lines(self, p: NodeProcess) -> list[str]:
        start = self.offsets.get(id(p), p.log_start)
        try:
            with open(p.log_path, "rb") as f:
                f.seek(start)
                data = f.read()
        except OSError:
            return []
        end = data.rfind(b"\n") + 1  # whole lines only: the rest is read next time
        self.offsets[id(p)] = start + end
        return data[:end].decode(errors="replace").splitlines()

    def _show(self, p: NodeProcess, line: str) -> None:
        n = self.shown.get(id(p), 0) + 1
        self.shown[id(p)] = n
        if n <= self.limit:
            print(f"[{p.name}] {line}", file=self.out, flush=True)
        elif n == self.limit + 1:
            print(f"[{p.name}] ... further warnings and errors are in {p.log_path}", file=self.out, flush=True)

    def start(self) -> "LogRelay":
        def loop():
            while not self._stop.wait(self.period_s):
                self.poll()

        self._thread = threading.Thread(target=loop, name="log-relay", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread and show what the logs hold by now."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2)
        self.poll()


def _param(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(_param(x) if not isinstance(x, str) else f"'{x}'" for x in v) + "]"
    return str(v)
