"""``irl-bench sweep`` against hostile results files, unreachable Ray clusters and SIGKILL.

A results file that cannot be read or appended to is refused like ``irl-bench run``
does: one line on stderr, exit code 2, the file's bytes unchanged and nothing else
written.  The cheapest smoke cell (N = 20, J = 3, about 0.6 s) is the only one run.
"""

from __future__ import annotations

import contextlib
import errno
import gzip
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from irl_bench.cli.parser import main as cli_main
from irl_bench.experiment.protocol import load_protocol
from irl_bench.experiment.sweep import run_sweep

CELL = "smoke/myopic/defaults/seed140"
OTHER_CELL = "smoke/myopic/defaults/seed180"
REPO = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(REPO)}


@pytest.fixture(scope="module")
def valid_lines(tmp_path_factory) -> list[str]:
    """Header and 15 rows of a results file holding :data:`OTHER_CELL` (so a sweep of
    :data:`CELL` on it would have work to do and reach the append)."""
    path = tmp_path_factory.mktemp("valid") / "runs.csv"
    report = run_sweep(
        load_protocol("smoke"), results=path, executor="serial", pattern=OTHER_CELL, progress=False
    )
    assert report.exit_code == 0 and report.rows_written == 15
    return path.read_text().splitlines(keepends=True)


def assert_one_line_refusal(code: int, err: str, *fragments: str) -> None:
    assert code == 2, err
    assert "Traceback" not in err, err
    assert err.count("\n") == 1 and err.startswith("irl-bench sweep: error: "), err
    for fragment in fragments:
        assert fragment in err, err


def listing(directory: Path) -> dict[str, bytes]:
    """Names in ``directory`` -> bytes of regular files (the kind for anything else).

    The sweep lock's sidecar (``*.lock``, :func:`irl_bench.experiment.sweep.lock_path`) is left
    out: it is created, kept and reused by design, and holds no rows."""
    entries = {}
    for path in sorted(directory.iterdir()):
        if path.name.endswith(".lock"):
            continue
        if path.is_symlink() or not (path.is_file() or path.is_dir()):
            entries[path.name] = b"<special>"
        elif path.is_dir():
            entries[path.name] = b"<dir>" + "|".join(p.name for p in path.iterdir()).encode()
        else:
            entries[path.name] = path.read_bytes()
    return entries


# --------------------------------------------------------------------------- hostile files


def _bytes(data: bytes, name: str = "runs.csv"):
    def make(directory: Path, lines: list[str]) -> Path:
        path = directory / name
        path.write_bytes(data)
        return path

    return make


def _derived(transform, name: str = "runs.csv"):
    def make(directory: Path, lines: list[str]) -> Path:
        path = directory / name
        path.write_bytes(transform(lines))
        return path

    return make


def _directory(directory: Path, lines: list[str]) -> Path:
    path = directory / "runs.csv"
    path.mkdir()
    return path


def _fifo(directory: Path, lines: list[str]) -> Path:
    path = directory / "runs.csv"
    os.mkfifo(path)
    return path


def _symlink_to_directory(directory: Path, lines: list[str]) -> Path:
    (directory / "target").mkdir()
    path = directory / "runs.csv"
    path.symlink_to(directory / "target")
    return path


def _under_a_file(directory: Path, lines: list[str]) -> Path:
    (directory / "blocker").write_bytes(b"a regular file\n")
    return directory / "blocker" / "runs.csv"


HOSTILE = {
    "header-mismatch": (_bytes(b"a,b,c\n1,2,3\n"), "header"),
    "extra-column": (_derived(lambda ls: (ls[0] + ls[1][:-1] + ",extra\n").encode()), "line 2"),
    "bom": (_derived(lambda ls: b"\xef\xbb\xbf" + "".join(ls).encode()), "header"),
    "crlf": (_derived(lambda ls: "".join(ls).replace("\n", "\r\n").encode()), "CRLF"),
    "torn-middle-line": (
        _derived(lambda ls: (ls[0] + ls[1][:60] + "\n" + "".join(ls[2:])).encode()),
        "line 2",
    ),
    "bad-quoting": (_derived(lambda ls: (ls[0] + '"unclosed' + ls[1]).encode()), "line 2"),
    "gz-target": (_derived(lambda ls: gzip.compress(ls[0].encode()), "runs.csv.gz"), "gunzip"),
    "directory": (_directory, "not a regular file"),
    "fifo": (_fifo, "not a regular file"),
    "symlink-to-directory": (_symlink_to_directory, "not a regular file"),
    "under-a-regular-file": (_under_a_file, "not a directory"),
}


@pytest.mark.slow
@pytest.mark.parametrize("kind", sorted(HOSTILE))
def test_a_hostile_results_file_is_a_one_line_refusal(sweep_cell, tmp_path, valid_lines, kind):
    make, fragment = HOSTILE[kind]
    results = make(tmp_path, valid_lines)
    before = listing(tmp_path)
    proc = sweep_cell(results)
    assert_one_line_refusal(proc.returncode, proc.stderr, fragment)
    assert listing(tmp_path) == before  # same bytes, no sidecar log, nothing new


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_a_regular_file_named_results_in_the_working_directory(sweep_cell, tmp_path):
    # The default results/smoke.csv cannot be created below a regular file.
    (tmp_path / "results").write_bytes(b"not a directory\n")
    proc = sweep_cell(None, cwd=tmp_path)
    assert_one_line_refusal(proc.returncode, proc.stderr, "results")
    assert listing(tmp_path) == {"results": b"not a directory\n"}


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="needs /proc/self/fd (Linux)")
def test_a_full_disk_during_the_append_is_a_one_line_refusal(
    tmp_path, valid_lines, monkeypatch, capsys
):
    results = tmp_path / "runs.csv"
    results.write_text("".join(valid_lines))
    before = listing(tmp_path)
    real_write = os.write

    def write(fd: int, data) -> int:
        if os.readlink(f"/proc/self/fd/{fd}") == str(results.resolve()):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_write(fd, data)

    monkeypatch.setattr(os, "write", write)
    argv = ["sweep", "smoke", "--cells", CELL, "--executor", "serial", "--no-progress",
            "--results", str(results)]  # fmt: skip
    code = cli_main(argv)
    assert_one_line_refusal(code, capsys.readouterr().err, "No space left on device")
    assert listing(tmp_path) == before


# --------------------------------------------------------------------------- real file systems


def _unshare_mount_available() -> bool:
    if sys.platform != "linux" or shutil.which("unshare") is None:
        return False
    probe = subprocess.run(
        ["unshare", "-m", "sh", "-c", "mount -t tmpfs -o size=64k tmpfs /mnt"],
        capture_output=True,
        timeout=30,
    )
    return probe.returncode == 0


NEEDS_MOUNT = pytest.mark.skipif(
    not _unshare_mount_available(),
    reason="needs `unshare -m` and tmpfs mounts (root or CAP_SYS_ADMIN); read-only files "
    "cannot be made otherwise for root, and the in-process ENOSPC test covers a full disk",
)

_IN_NAMESPACE = textwrap.dedent(
    """
    import json, os, subprocess, sys
    from pathlib import Path
    mount, mode, text, cell = Path(sys.argv[1]), sys.argv[2], sys.argv[3], sys.argv[4]
    results = mount / "runs.csv"
    results.write_text(text)
    if mode == "full":
        with open(mount / "filler", "wb", buffering=0) as handle:
            try:
                while True:
                    handle.write(b"\\0" * 4096)
            except OSError:
                pass
    else:
        subprocess.run(["mount", "-o", "remount,ro", str(mount)], check=True)
    def listing():
        return {p.name: p.read_bytes().hex() for p in sorted(mount.iterdir())
                if p.name != "filler" and not p.name.endswith(".lock")}
    before = listing()
    argv = [sys.executable, "-m", "irl_bench", "sweep", "smoke", "--cells", cell,
            "--executor", "serial", "--no-progress"]
    if mode == "default-results":
        proc = subprocess.run(argv, capture_output=True, text=True, cwd=mount)
    else:
        proc = subprocess.run(argv + ["--results", str(results)], capture_output=True, text=True)
    after = listing()
    print(json.dumps({"code": proc.returncode, "err": proc.stderr, "same": after == before,
                      "sizes": [len(before["runs.csv"]) // 2, len(after["runs.csv"]) // 2]}))
    """
)


@NEEDS_MOUNT
# "full": os.write fills the slack of the file's last page before ENOSPC, so part of
# the batch reaches the file; results.append_rows truncates it back (all or nothing).
@pytest.mark.slow
@pytest.mark.parametrize("mode", ["read-only", "default-results", "full"])
def test_a_real_read_only_or_full_file_system(tmp_path, valid_lines, mode):
    mount = tmp_path / "mnt"
    mount.mkdir()
    script = 'mount -t tmpfs -o size=512k tmpfs "$1" && shift && exec "$@"'
    proc = subprocess.run(
        ["unshare", "-m", "sh", "-c", script, "sh", str(mount), sys.executable, "-c",
         _IN_NAMESPACE, str(mount), mode, "".join(valid_lines), CELL],
        capture_output=True, text=True, timeout=180, env=ENV,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    fragment = "No space left on device" if mode == "full" else "not"
    assert_one_line_refusal(result["code"], result["err"], fragment)
    assert result["same"], result


# --------------------------------------------------------------------------- Ray addresses


@pytest.mark.slow
def test_ray_address_with_nothing_listening_fails_at_once(sweep_cell, tmp_path):
    pytest.importorskip("ray")
    started = time.monotonic()
    proc = sweep_cell(tmp_path / "runs.csv", "--executor", "ray", "--address", "127.0.0.1:1")
    took = time.monotonic() - started
    assert_one_line_refusal(proc.returncode, proc.stderr, "no Ray cluster reachable at 127.0.0.1:1")
    assert took < 30, took
    assert listing(tmp_path) == {}


@pytest.mark.slow
def test_ray_address_that_never_answers_fails_within_the_timeout(tmp_path):
    pytest.importorskip("ray")
    # A port that accepts connections and says nothing: Ray would retry for minutes.
    with socket.create_server(("127.0.0.1", 0)) as server:
        port = server.getsockname()[1]
        started = time.monotonic()
        proc = subprocess.run(
            [sys.executable, "-m", "irl_bench", "sweep", "smoke", "--cells", CELL,
             "--executor", "ray", "--address", f"127.0.0.1:{port}", "--no-progress",
             "--results", str(tmp_path / "runs.csv")],
            capture_output=True, text=True, timeout=120,
            env={**ENV, "IRL_BENCH_RAY_TIMEOUT": "3"},
        )  # fmt: skip
        took = time.monotonic() - started
    assert_one_line_refusal(proc.returncode, proc.stderr, "within 3 s", "IRL_BENCH_RAY_TIMEOUT")
    assert took < 30, took
    assert listing(tmp_path) == {}


@pytest.mark.slow
@pytest.mark.parametrize("value", ["soon", "0", "-5", "nan", "1e9"])
def test_a_bad_ray_timeout_is_a_one_line_refusal(tmp_path, value):
    pytest.importorskip("ray")
    proc = subprocess.run(
        [sys.executable, "-m", "irl_bench", "sweep", "smoke", "--cells", CELL, "--executor",
         "ray", "--address", "127.0.0.1:1", "--no-progress", "--results",
         str(tmp_path / "runs.csv")],
        capture_output=True, text=True, timeout=120,
        env={**ENV, "IRL_BENCH_RAY_TIMEOUT": value},
    )  # fmt: skip
    assert_one_line_refusal(proc.returncode, proc.stderr, "IRL_BENCH_RAY_TIMEOUT")


# --------------------------------------------------------------------------- SIGKILL


def _stat(pid: int) -> tuple[str, int, int]:
    """(state, ppid, start time) of ``pid`` from /proc."""
    data = Path(f"/proc/{pid}/stat").read_bytes()
    fields = data[data.rindex(b")") + 2 :].split()
    return fields[0].decode(), int(fields[1]), int(fields[19])


def descendants(root: int) -> dict[int, int]:
    """pid -> start time of every process below ``root`` (psutil is not a dependency)."""
    table = {}
    for name in os.listdir("/proc"):
        if name.isdigit():
            try:
                table[int(name)] = _stat(int(name))
            except (OSError, ValueError, IndexError):
                pass
    found: dict[int, int] = {}
    frontier = [root]
    while frontier:
        parent = frontier.pop()
        for pid, (_, ppid, start) in table.items():
            if ppid == parent and pid not in found:
                found[pid] = start
                frontier.append(pid)
    return found


def still_running(processes: dict[int, int]) -> list[str]:
    """Command lines of the ``processes`` (pid -> start time) still running."""
    alive = []
    for pid, start in processes.items():
        try:
            state, _, now = _stat(pid)
            command = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ")
        except (OSError, ValueError, IndexError):
            continue
        if now == start and state not in ("Z", "X"):
            alive.append(f"{pid}: {command.decode(errors='replace')[:100]}")
    return alive


def _kill_and_watch(tmp_path: Path, executor: str, ready, within: float) -> None:
    """Start ``sweep smoke`` on ``executor``, wait until ``ready(descendants)``, SIGKILL
    the sweep alone (not its group) and assert that every descendant is gone within
    ``within`` seconds."""
    results = tmp_path / "runs.csv"
    process = subprocess.Popen(
        [sys.executable, "-m", "irl_bench", "sweep", "smoke", "--executor", executor,
         "--workers", "2", "--results", str(results), "--no-progress"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV, start_new_session=True,
    )  # fmt: skip
    tracked: dict[int, int] = {}
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            assert process.poll() is None, "the sweep ended before it could be killed"
            tracked.update(descendants(process.pid))
            if ready(tracked, results):
                break
            time.sleep(0.1)
        else:
            raise AssertionError(f"the sweep never got ready: {still_running(tracked)}")
        tracked.update(descendants(process.pid))
        assert process.poll() is None, "the sweep ended before it could be killed"
        alive_at_kill = still_running(tracked)
        os.kill(process.pid, signal.SIGKILL)
        process.wait()
        deadline = time.monotonic() + within
        while still_running(tracked) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not still_running(tracked), (
            f"left running {within} s after the kill: {still_running(tracked)} (of {alive_at_kill})"
        )
    finally:
        for pid, start in tracked.items():
            with contextlib.suppress(OSError, ValueError, IndexError):
                if _stat(pid)[2] == start:
                    os.kill(pid, signal.SIGKILL)
        if process.poll() is None:
            process.kill()
            process.wait()


def _process_workers_busy(tracked: dict[int, int], results: Path) -> bool:
    commands = still_running(tracked)
    workers = [c for c in commands if "multiprocessing.spawn" in c]
    # Two workers alive and the first cell written: the sweep is mid-run.
    return len(workers) == 2 and results.is_file() and results.stat().st_size > 2000


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").is_file(), reason="reads /proc (Linux)")
def test_sigkill_of_a_process_sweep_leaves_no_process_behind(tmp_path):
    _kill_and_watch(tmp_path, "process", _process_workers_busy, within=20)


def _ray_tasks_running(tracked: dict[int, int], results: Path) -> bool:
    commands = still_running(tracked)
    agents = [c for c in commands if "Agent" in c or "agent" in c]
    return len(agents) >= 2 and results.is_file() and results.stat().st_size > 2000


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").is_file(), reason="reads /proc (Linux)")
def test_sigkill_of_a_ray_sweep_leaves_no_process_behind(tmp_path):
    pytest.importorskip("ray")
    _kill_and_watch(tmp_path, "ray", _ray_tasks_running, within=30)


def _token_holders(prefix: bytes) -> list[int]:
    holders = []
    for name in os.listdir("/proc"):
        if name.isdigit():
            try:
                env = Path(f"/proc/{name}/environ").read_bytes().split(b"\0")
                state = _stat(int(name))[0]
            except (OSError, ValueError, IndexError):
                continue
            if state not in ("Z", "X") and any(e.startswith(prefix) for e in env):
                holders.append(int(name))
    return holders


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/environ").is_file(), reason="reads /proc (Linux)")
def test_the_ray_guardian_stops_only_the_processes_ray_started(tmp_path):
    pytest.importorskip("ray")
    from irl_bench.experiment.executors.ray import GUARDIAN_TOKEN_ENV

    bystander = subprocess.Popen(["sleep", "300"])
    try:
        report = run_sweep(
            load_protocol("smoke"), results=tmp_path / "runs.csv", executor="ray", workers=1,
            pattern=CELL, progress=False,
        )  # fmt: skip
        assert report.exit_code == 0 and report.rows_written == 15
        assert bystander.poll() is None, "the guardian killed a process Ray did not start"
        mine = f"{GUARDIAN_TOKEN_ENV}={os.getpid()}-".encode()
        assert _token_holders(mine) == []
    finally:
        bystander.kill()
        bystander.wait()
