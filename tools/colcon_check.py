"""Build this package in a throwaway colcon workspace and run ``colcon test`` there, as a ROS user would.

    .venv/bin/python tools/colcon_check.py [--work DIR] [--keep] [--venv DIR] [--json] [--pytest-args ARG ...]

Steps, each timed: a throwaway venv (``--venv`` reuses one made earlier) with the project's pinned dependencies
(``requirements.txt`` and ``constraints.txt``, setuptools left out) plus ``colcon-common-extensions`` and
``setuptools<80`` (what ``colcon build --symlink-install`` needs; the project's own ``.venv`` is not touched); a copy of
the work tree (git's tracked and untracked-but-not-ignored files) as ``WORK/ws/src/chute_mapper``; ``colcon build``;
``colcon test --return-code-on-test-failure`` with ``--pytest-args`` (default ``SELECTION``: a small selection that
runs the node executables from the workspace's ``install/chute_mapper/lib/chute_mapper``); the counts read from the
JUnit file colcon's pytest writes. Every process gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``; nothing of the
project's venv leaks in (its ``bin`` on ``PATH``, ``LD_LIBRARY_PATH``, ``VIRTUAL_ENV``, the ROS wheels' bootstrap
flag). Prints one line per step and a summary (``--json``: the summary as JSON on stdout). Exit status 0 when the
build finished, more than 0 tests ran and none failed or errored; 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "chute_mapper"
COLCON = ["colcon-common-extensions==0.3.0", "setuptools<80"]  # colcon build --symlink-install needs setuptools < 80
SELECTION = ["-m", "not slow", "test/test_ros_package.py", "test/test_packaging.py", "test/test_layers.py",
             "test/test_cli.py::test_console_script_is_installed"]
DROP = ("VIRTUAL_ENV", "PYTHONPATH", "PYTHONHOME", "AMENT_PREFIX_PATH", "COLCON_PREFIX_PATH", "LD_LIBRARY_PATH",
        "_ROS_WHEELS_BOOTSTRAP_COMPLETE", "FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def clean_env(log_dir: Path, base: dict | None = None) -> dict[str, str]:
    """The environment of every step: this process's, less what points into the project's venv (or another
    workspace), with DDS on loopback and ROS logs in ``log_dir``."""
    env = {k: v for k, v in (os.environ if base is None else base).items() if k not in DROP}
    project_bin = str(Path(sys.prefix) / "bin")
    env["PATH"] = os.pathsep.join(p for p in env.get("PATH", os.defpath).split(os.pathsep) if p and p != project_bin)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_LOG_DIR"] = str(log_dir)
    env["PYTHONUNBUFFERED"] = "1"
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    return env


def _step(what: str, argv: list[str], env: dict[str, str], cwd: Path, log: Path, timeout: float) -> float:
    """Run one step, its output into ``log``; returns its seconds, or raises RuntimeError with the log's tail."""
    t0 = time.monotonic()
    with open(log, "w") as f:
        try:
            r = subprocess.run(argv, env=env, cwd=cwd, stdout=f, stderr=subprocess.STDOUT, timeout=timeout)
            code = r.returncode
        except subprocess.TimeoutExpired:
            code = f"timed out after {timeout:.0f} s"
    seconds = time.monotonic() - t0
    print(f"colcon_check: {what}: {seconds:.1f} s (status {code}; log {log})", file=sys.stderr, flush=True)
    if code != 0:
        tail = "\n".join(log.read_text(errors="replace").splitlines()[-40:])
        raise RuntimeError(f"{what} failed (status {code}); the end of {log}:\n{tail}")
    return seconds


def make_venv(venv: Path, env: dict[str, str], logs: Path) -> float:
    """A venv with the project's pinned dependencies (setuptools left to colcon's cap) and colcon."""
    t = _step("venv", [sys.executable, "-m", "venv", str(venv)], env, ROOT, logs / "venv.log", 300)
    req = logs / "requirements.txt"
    req.write_text("".join(line for line in (ROOT / "requirements.txt").read_text().splitlines(keepends=True)
                           if not line.strip().lower().startswith("setuptools")))
    pip = [str(venv / "bin" / "python"), "-m", "pip", "install", "-q", "-r", str(req),
           "-c", str(ROOT / "constraints.txt"), *COLCON]
    return t + _step("pip install (project's pins + colcon)", pip, env, ROOT, logs / "pip.log", 1800)


def copy_tree(dest: Path) -> int:
    """The work tree's files (tracked, and untracked ones git does not ignore) copied to ``dest``; how many."""
    r = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT,
                       capture_output=True)
    if r.returncode != 0:
        raise RuntimeError(f"git ls-files in {ROOT} failed (a git checkout is copied): {r.stderr.decode().strip()}")
    names = [n for n in r.stdout.decode().split("\0") if n]
    n = 0
    for name in names:
        src = ROOT / name
        if src.is_file():  # a file deleted but not yet staged is still listed
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)
            n += 1
    return n


def junit_counts(path: Path) -> dict[str, int]:
    """tests, failures, errors, skipped of a JUnit XML file (pytest's: a testsuites root or one testsuite)."""
    root = ET.parse(path).getroot()
    suites = [root] if root.tag == "testsuite" else root.findall("testsuite")
    return {k: sum(int(s.get(k, 0)) for s in suites) for k in ("tests", "failures", "errors", "skipped")}


def built_packages(ws: Path) -> list[str]:
    """Packages colcon finished: those with an install prefix holding their ament index marker."""
    marker = Path("share") / "ament_index" / "resource_index" / "packages"
    return sorted(p.name for p in (ws / "install").iterdir() if (p / marker / p.name).is_file())


def run_check(work: Path, venv: Path | None, pytest_args: list[str]) -> dict:
    """Every step in ``work``; the summary (seconds per step, packages, test counts)."""
    logs, ws = work / "logs", work / "ws"
    logs.mkdir(parents=True, exist_ok=True)
    env = clean_env(work / "ros_log")
    out: dict = {"seconds": {}}
    if venv is None:
        venv = work / "venv"
        out["seconds"]["venv"] = round(make_venv(venv, env, logs), 1)
    colcon = str(venv / "bin" / "colcon")
    out["files_copied"] = copy_tree(ws / "src" / PACKAGE)
    build = [colcon, "build", "--event-handlers", "console_direct+"]
    out["seconds"]["build"] = round(_step("colcon build", build, env, ws, logs / "build.log", 900), 1)
    out["packages_built"] = built_packages(ws)
    # colcon reads an argument that starts with - as its own: a leading space keeps it pytest's (colcon strips it)
    test = [colcon, "test", "--return-code-on-test-failure", "--event-handlers", "console_direct+",
            "--pytest-args", *(f" {a}" if a.startswith("-") else a for a in pytest_args)]
    try:
        out["seconds"]["test"] = round(_step("colcon test", test, env, ws, logs / "test.log", 3600), 1)
        out["test_status"] = 0
    except RuntimeError as exc:
        out["test_status"] = str(exc).splitlines()[0]
    junit = ws / "build" / PACKAGE / "pytest.xml"
    out.update(junit_counts(junit) if junit.is_file() else {"tests": 0, "failures": 0, "errors": 0, "skipped": 0})
    out["ok"] = (out["packages_built"] == [PACKAGE] and out["tests"] > 0 and out["test_status"] == 0
                 and out["failures"] == 0 and out["errors"] == 0)
    return out


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="colcon_check", description=__doc__.split("\n\n")[0])
    p.add_argument("--work", type=Path, help="folder for the venv, the workspace and the logs (default: a new "
                   "temporary folder, removed afterwards unless --keep)")
    p.add_argument("--keep", action="store_true", help="keep the temporary folder")
    p.add_argument("--venv", type=Path, help="a venv made by an earlier run (WORK/venv), reused as it is")
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    p.add_argument("--pytest-args", nargs=argparse.REMAINDER, default=SELECTION,
                   help="arguments of pytest, passed to colcon test --pytest-args (last on the command line; "
                   f"default: {' '.join(SELECTION)})")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    a = parse_args(argv)
    work = a.work or Path(tempfile.mkdtemp(prefix="colcon_check_"))
    try:
        out = run_check(work.resolve(), a.venv.resolve() if a.venv else None, a.pytest_args)
    except RuntimeError as exc:
        print(f"colcon_check: error: {exc}", file=sys.stderr)
        return 1
    finally:
        if a.work is None and not a.keep:
            shutil.rmtree(work, ignore_errors=True)
        else:
            print(f"colcon_check: kept {work}", file=sys.stderr)
    if a.json:
        print(json.dumps(out))
    else:
        print(f"packages built: {', '.join(out['packages_built']) or 'none'}; tests: {out['tests']}, failures: "
              f"{out['failures']}, errors: {out['errors']}, skipped: {out['skipped']}; seconds: {out['seconds']}; "
              f"{'OK' if out['ok'] else 'FAILED'}")
    return 0 if out["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
