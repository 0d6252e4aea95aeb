"""``irl-bench leaderboard`` against hostile inputs and output locations.

Every refusal is one line on stderr with exit code 2, and the output directory is left
exactly as it was (same names, same bytes): inputs are checked first, the files are
written into a staging directory, and moved into place only when all of them exist.
"""

from __future__ import annotations

import errno
import os
import shutil
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import pandas as pd
import pytest

from irl_bench.cli.parser import main as cli_main
from irl_bench.reports.generated import MANIFEST, is_marked, manifest_bytes, read_manifest, sha256
from irl_bench.reports.leaderboard import write_leaderboard

FIXTURE = Path(__file__).resolve().parents[1] / "data" / "leaderboard_fixture.csv"
REPO = Path(__file__).resolve().parents[2]

OLD = {
    "summary.csv": b"old summary\n",
    "reproduction.csv": b"old reproduction\n",
    "tables.tex": b"% old tables\n",
    "README.md": b"# old readme\n",
    "fig2a.png": b"old figure",
    "NOTES.md": b"hand-written notes\n",
}
"""An earlier leaderboard in the output directory (distinct bytes, so a rewrite shows)."""


def earlier_manifest(files: dict[str, bytes]) -> bytes:
    """The manifest an earlier call would have left beside ``files`` (NOTES.md aside)."""
    return manifest_bytes({n: [sha256(d)] for n, d in files.items() if n != "NOTES.md"})


def snapshot(directory: Path) -> dict[str, bytes]:
    """Every entry under ``directory`` (hidden ones too) -> its bytes, or its kind for a
    directory, symlink or FIFO (which are never read: opening a FIFO blocks)."""
    if not directory.exists():
        return {}
    entries = {}
    for path in sorted(directory.rglob("*")):
        key = path.relative_to(directory).as_posix()
        mode = path.lstat().st_mode
        if stat.S_ISLNK(mode):
            entries[key] = b"<symlink to " + os.readlink(path).encode() + b">"
        elif stat.S_ISDIR(mode):
            entries[key] = b"<dir>"
        elif stat.S_ISREG(mode):
            entries[key] = path.read_bytes()
        else:
            entries[key] = b"<special>"
    return entries


@pytest.fixture
def board(tmp_path: Path) -> Path:
    out = tmp_path / "board"
    out.mkdir()
    for name, data in OLD.items():
        (out / name).write_bytes(data)
    (out / MANIFEST).write_bytes(earlier_manifest(OLD))
    return out


def run_cli(capsys, *argv: str) -> tuple[int, str]:
    code = cli_main(["leaderboard", "--results", str(FIXTURE), *argv])
    return code, capsys.readouterr().err


def assert_one_line_refusal(code: int, err: str, *fragments: str) -> None:
    assert code == 2, err
    assert "Traceback" not in err
    assert err.count("\n") == 1 and err.startswith("irl-bench leaderboard: error: "), err
    for fragment in fragments:
        assert fragment in err, err


# --------------------------------------------------------------------------- bad inputs


def _missing(tmp_path: Path) -> Path:
    return tmp_path / "missing.md"


def _binary(tmp_path: Path) -> Path:
    path = tmp_path / "notes.bin"
    path.write_bytes(bytes(range(256)) * 4)
    return path


def _nul_bytes(tmp_path: Path) -> Path:
    path = tmp_path / "notes.md"
    path.write_bytes(b"valid ascii\x00\x00\x00 with NULs\n")
    return path


def _directory(tmp_path: Path) -> Path:
    path = tmp_path / "notes_dir"
    path.mkdir()
    return path


def _fifo(tmp_path: Path) -> Path:
    path = tmp_path / "notes.fifo"
    os.mkfifo(path)
    return path


@pytest.mark.parametrize(
    ("make_notes", "fragment"),
    [
        (_missing, "does not exist"),
        (_binary, "not UTF-8"),
        (_nul_bytes, "NUL"),
        (_directory, "not a regular file"),
        (_fifo, "not a regular file"),
    ],
    ids=["missing", "binary", "nul-bytes", "directory", "fifo"],
)
@pytest.mark.parametrize("plots", [False, True], ids=["no-plots", "plots"])
def test_bad_notes_are_refused_before_anything_is_written(
    board, tmp_path, capsys, make_notes, fragment, plots
):
    notes = make_notes(tmp_path)
    before = snapshot(board)
    argv = ["--out", str(board), "--notes", str(notes)] + ([] if plots else ["--no-plots"])
    code, err = run_cli(capsys, *argv)
    assert_one_line_refusal(code, err, fragment, str(notes))
    assert snapshot(board) == before


def test_a_binary_default_notes_file_is_refused(board, capsys):
    (board / "NOTES.md").write_bytes(b"\xff\xfe\x00binary")
    before = snapshot(board)
    code, err = run_cli(capsys, "--out", str(board), "--no-plots")
    assert_one_line_refusal(code, err, "NOTES.md", "not UTF-8")
    assert snapshot(board) == before


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_a_corrupt_sweep_log_is_refused_naming_its_line(board, tmp_path, capsys):
    results = tmp_path / "runs.csv"
    shutil.copy(FIXTURE, results)
    log = tmp_path / "runs.csv.sweeps.jsonl"
    log.write_text('{"protocol": "x"}\nnot json\n')
    before = snapshot(board)
    code = cli_main(["leaderboard", "--results", str(results), "--out", str(board), "--no-plots"])
    err = capsys.readouterr().err
    assert_one_line_refusal(code, err, "runs.csv.sweeps.jsonl, line 1")
    assert snapshot(board) == before


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_a_torn_final_sweep_log_line_is_ignored(tmp_path):
    results = tmp_path / "runs.csv"
    shutil.copy(FIXTURE, results)
    record = (
        '{"protocol": "digiovanni2020", "executor": "serial", "workers": 1, "cpu_count": 2, '
        '"completed": 12, "skipped": 0, "failed": 0, "wall_seconds": 3.5}\n'
    )
    (tmp_path / "runs.csv.sweeps.jsonl").write_text(record + '{"protocol": "digi')
    written = write_leaderboard([results], tmp_path / "board", plots=False)
    readme = (written.out / "README.md").read_text()
    assert "| digiovanni2020 | serial | 1 | 2 | 12 | 0 | 0 | 3.5 |" in readme


# --------------------------------------------------------------------------- bad outputs


def test_out_an_existing_file_is_refused(tmp_path, capsys):
    out = tmp_path / "board"
    out.write_bytes(b"not a directory\n")
    code, err = run_cli(capsys, "--out", str(out), "--no-plots")
    assert_one_line_refusal(code, err, "not a directory")
    assert out.read_bytes() == b"not a directory\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["board"]


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_out_under_a_regular_file_is_refused(tmp_path, capsys):
    # Creating anything below a regular file fails for root too (ENOTDIR).
    blocker = tmp_path / "file"
    blocker.write_bytes(b"x")
    code, err = run_cli(capsys, "--out", str(blocker / "board"), "--no-plots")
    assert_one_line_refusal(code, err, "cannot write")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


@pytest.mark.parametrize("kind", ["directory", "symlink", "fifo"])
def test_a_non_regular_output_file_is_refused(board, tmp_path, capsys, kind):
    target = board / "tables.tex"
    target.unlink()
    if kind == "directory":
        target.mkdir()
    elif kind == "symlink":
        elsewhere = tmp_path / "elsewhere.tex"
        elsewhere.write_bytes(b"someone else's file\n")
        target.symlink_to(elsewhere)
    else:
        os.mkfifo(target)
    before = snapshot(board)
    code, err = run_cli(capsys, "--out", str(board), "--no-plots")
    assert_one_line_refusal(code, err, "tables.tex", "not a regular file")
    assert snapshot(board) == before
    if kind == "symlink":
        assert (tmp_path / "elsewhere.tex").read_bytes() == b"someone else's file\n"


def _fail_writes_into(monkeypatch, directory: Path, after: int) -> list[int]:
    """Make ``os.write`` on files below ``directory`` fail with ENOSPC after ``after``
    successful writes; returns the list that counts the writes."""
    real_write = os.write
    calls: list[int] = []
    prefix = str(directory.resolve())

    def write(fd: int, data) -> int:
        try:
            target = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            target = ""
        if target.startswith(prefix):
            if len(calls) >= after:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            calls.append(fd)
        return real_write(fd, data)

    monkeypatch.setattr(os, "write", write)
    return calls


@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="needs /proc/self/fd (Linux)")
@pytest.mark.parametrize("after", [0, 1, 3])
@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_a_full_disk_leaves_the_old_leaderboard(board, monkeypatch, capsys, after):
    before = snapshot(board)
    calls = _fail_writes_into(monkeypatch, board, after)
    code, err = run_cli(capsys, "--out", str(board), "--no-plots")
    assert_one_line_refusal(code, err, "cannot write", "No space left on device")
    assert len(calls) == after  # the failure came where it was planted
    assert snapshot(board) == before


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/fd").is_dir(), reason="needs /proc/self/fd (Linux)")
def test_a_full_disk_while_saving_a_figure_leaves_the_old_leaderboard(board, monkeypatch, capsys):
    before = snapshot(board)
    # summary.csv, reproduction.csv, tables.tex and README.md are written after the figures.
    _fail_writes_into(monkeypatch, board, 2)
    code, err = run_cli(capsys, "--out", str(board))
    assert_one_line_refusal(code, err, "No space left on device")
    assert snapshot(board) == before


# --------------------------------------------------------------------------- publishing


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_a_successful_call_replaces_every_file_and_removes_stale_ones(board, capsys):
    # A figure and the reproduction table of an earlier call that this call does not
    # produce would describe other rows: they go.
    stale = b"stale figure of an earlier protocol"
    (board / "fig4e.png").write_bytes(stale)
    (board / MANIFEST).write_bytes(earlier_manifest({**OLD, "fig4e.png": stale}))
    code, err = run_cli(capsys, "--out", str(board), "--no-plots")
    assert code == 0, err
    names = sorted(p.name for p in board.iterdir())
    assert names == [
        MANIFEST,
        "NOTES.md",
        "README.md",
        "improvement.csv",
        "index.html",
        "reproduction.csv",
        "statistics.csv",
        "summary.csv",
        "table-digiovanni2020-all.tex",
        "table-digiovanni2020-boltzmann.tex",
        "table-digiovanni2020-myopic.tex",
        "table-digiovanni2020-reproduction.tex",
        "table-digiovanni2020-statistics.tex",
        "tables.tex",
    ]
    assert (board / "NOTES.md").read_bytes() == OLD["NOTES.md"]
    assert "hand-written notes" in (board / "README.md").read_text()
    assert len(pd.read_csv(board / "summary.csv")) == 15


@pytest.mark.slow
def test_killed_between_moves_every_file_is_old_or_new_and_readme_last(
    board, tmp_path, monkeypatch
):
    fresh = tmp_path / "fresh"
    names = [p.name for p in write_leaderboard([FIXTURE], fresh, plots=False, n_boot=50).files]
    assert names[-1] == "README.md"
    new = snapshot(fresh)
    real_replace = os.replace
    for moves in range(len(names)):  # a kill before each move; README.md is the last
        out = tmp_path / f"board{moves}"
        shutil.copytree(board, out)
        done: list[str] = []

        def replace(src, dst, moves=moves, done=done):
            if Path(dst).name == MANIFEST:  # the manifest of old and new bytes, written first
                return real_replace(src, dst)
            if len(done) == moves:
                raise KeyboardInterrupt  # stands in for a SIGKILL between two moves
            real_replace(src, dst)
            done.append(Path(dst).name)

        monkeypatch.setattr(os, "replace", replace)
        with pytest.raises(KeyboardInterrupt):
            write_leaderboard([FIXTURE], out, plots=False, n_boot=50)
        monkeypatch.setattr(os, "replace", real_replace)
        assert done == names[:moves]
        manifest = read_manifest(out)
        for name in names:
            path = out / name
            if path.exists():  # old or new, it is irl_bench's: the next call replaces it
                assert is_marked(path, manifest), (moves, name)
            if name in done:
                assert path.read_bytes() == new[name], (moves, name)
            elif name in OLD:
                assert path.read_bytes() == OLD[name], (moves, name)
            else:
                assert not path.exists(), (moves, name)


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
    reason="needs `unshare -m` and tmpfs mounts (root or CAP_SYS_ADMIN); the in-process "
    "ENOSPC tests above cover the same code path",
)

_IN_NAMESPACE = textwrap.dedent(
    """
    import json, os, subprocess, sys
    from pathlib import Path
    mount, mode, fixture = Path(sys.argv[1]), sys.argv[2], sys.argv[3]
    out = mount / "board"
    out.mkdir()
    for name, data in json.loads(sys.argv[4]).items():
        (out / name).write_text(data)
    def snapshot():
        return {p.name: p.read_bytes().decode() for p in sorted(out.iterdir())}
    before = snapshot()
    if mode == "read-only":
        subprocess.run(["mount", "-o", "remount,ro", str(mount)], check=True)
    else:
        free = os.statvfs(mount).f_bavail * os.statvfs(mount).f_frsize
        with open(mount / "filler", "wb") as handle:
            handle.write(b"\\0" * max(0, free - 8192))
    proc = subprocess.run(
        [sys.executable, "-m", "irl_bench", "leaderboard", "--results", fixture,
         "--out", str(out)],
        capture_output=True, text=True,
    )
    print(json.dumps({"code": proc.returncode, "err": proc.stderr,
                      "same": snapshot() == before,
                      "entries": sorted(p.name for p in out.iterdir())}))
    """
)


@pytest.mark.slow
@NEEDS_MOUNT
@pytest.mark.parametrize("mode", ["read-only", "full"])
def test_a_real_read_only_or_full_file_system(tmp_path, mode):
    import json

    mount = tmp_path / "mnt"
    mount.mkdir()
    old = {name: data.decode("latin-1") for name, data in OLD.items() if name != "fig2a.png"}
    old[MANIFEST] = earlier_manifest({n: d.encode("latin-1") for n, d in old.items()}).decode()
    script = 'mount -t tmpfs -o size=256k tmpfs "$1" && shift && exec "$@"'
    proc = subprocess.run(
        ["unshare", "-m", "sh", "-c", script, "sh", str(mount), sys.executable, "-c",
         _IN_NAMESPACE, str(mount), mode, str(FIXTURE), json.dumps(old)],
        capture_output=True, text=True, timeout=120,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert_one_line_refusal(result["code"], result["err"], "cannot write")
    assert result["same"]
    assert result["entries"] == sorted(old)  # no staging directory left behind
