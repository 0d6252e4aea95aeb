"""Outputs never destroy what irl_bench did not write (issue 22, case 1).

``leaderboard --out DIR`` refuses (exit 2, one line, DIR unchanged) an input or a file
without irl_bench's generated mark under a name it would write or remove, and replaces
them with ``--force``; every file it writes can be told apart afterwards (the text mark
of its format, or its SHA-256 in the manifest).  ``demos --plot`` refuses to replace a
PNG it did not write without ``--overwrite``; ``sweep --results`` never appends to a file
that is not a results file.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from irl_bench.cli.parser import main as cli_main
from irl_bench.reports.generated import (
    MANIFEST,
    PNG_KEY,
    TEXT_MARKS,
    is_marked,
    png_marked,
    read_manifest,
)
from irl_bench.reports.leaderboard import write_leaderboard

from .test_output_dir import FIXTURE, assert_one_line_refusal, snapshot

REFUSAL = "irl-bench replaces only files it wrote"


def leaderboard(capsys, *argv: str) -> tuple[int, str]:
    code = cli_main(["leaderboard", *argv])
    return code, capsys.readouterr().err


@pytest.fixture
def lbd(tmp_path: Path) -> Path:
    """A directory holding a copy of the results fixture, as in the issue's case."""
    out = tmp_path / "lbd"
    out.mkdir()
    return out


# --------------------------------------------------------------------------- the cases


def test_an_input_named_like_an_output_and_a_foreign_figure_are_kept(lbd, capsys):
    # cp base.csv lbd/reproduction.csv; echo x > lbd/fig2a.png;
    # irl-bench leaderboard --results lbd/reproduction.csv --out lbd --no-plots
    shutil.copy(FIXTURE, lbd / "reproduction.csv")
    (lbd / "fig2a.png").write_bytes(b"x\n")
    before = snapshot(lbd)
    argv = ["--results", str(lbd / "reproduction.csv"), "--out", str(lbd), "--no-plots"]
    code, err = leaderboard(capsys, *argv)
    assert_one_line_refusal(code, err, "fig2a.png", "reproduction.csv", REFUSAL, "--force")
    assert snapshot(lbd) == before


def test_an_input_named_summary_csv_is_not_replaced(lbd, capsys):
    shutil.copy(FIXTURE, lbd / "summary.csv")
    before = snapshot(lbd)
    code, err = leaderboard(
        capsys, "--results", str(lbd / "summary.csv"), "--out", str(lbd), "--no-plots"
    )
    assert_one_line_refusal(code, err, "summary.csv (an input of this call)")
    assert snapshot(lbd) == before


def test_an_input_is_recognised_through_a_hard_link_and_a_relative_path(
    lbd, tmp_path, capsys, monkeypatch
):
    results = tmp_path / "rows.csv"
    shutil.copy(FIXTURE, results)
    os.link(results, lbd / "statistics.csv")  # same inode, other name
    before = snapshot(lbd)
    code, err = leaderboard(capsys, "--results", str(results), "--out", str(lbd), "--no-plots")
    assert_one_line_refusal(code, err, "statistics.csv (an input of this call)")
    assert snapshot(lbd) == before
    # the input given relative to another working directory
    (lbd / "statistics.csv").unlink()
    shutil.copy(FIXTURE, lbd / "improvement.csv")
    monkeypatch.chdir(lbd)
    code, err = leaderboard(capsys, "--results", "improvement.csv", "--out", ".", "--no-plots")
    assert_one_line_refusal(code, err, "improvement.csv (an input of this call)")


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_a_notes_file_named_like_an_output_is_an_input(lbd, tmp_path, capsys):
    write_leaderboard([FIXTURE], lbd, plots=False, n_boot=50)
    before = snapshot(lbd)
    # the generated README.md carries the mark, but this call reads it as its notes
    argv = ["--results", str(FIXTURE), "--out", str(lbd), "--notes", str(lbd / "README.md")]
    code, err = leaderboard(capsys, *argv, "--no-plots")
    assert_one_line_refusal(code, err, "README.md (an input of this call)")
    assert snapshot(lbd) == before


def test_a_users_own_readme_is_not_overwritten(lbd, capsys):
    (lbd / "README.md").write_text("# My project\n\nhand-written\n")
    before = snapshot(lbd)
    code, err = leaderboard(capsys, "--results", str(FIXTURE), "--out", str(lbd), "--no-plots")
    assert_one_line_refusal(code, err, "README.md (no irl-bench generated mark")
    assert snapshot(lbd) == before


@pytest.mark.parametrize(
    "name", ["summary.csv", "statistics.csv", "tables.tex", "index.html", "profiles-x.png"]
)
def test_every_output_name_is_guarded(lbd, capsys, name):
    (lbd / name).write_bytes(b"someone else's file\n")
    before = snapshot(lbd)
    code, err = leaderboard(capsys, "--results", str(FIXTURE), "--out", str(lbd), "--no-plots")
    assert_one_line_refusal(code, err, name, REFUSAL)
    assert snapshot(lbd) == before


def test_a_foreign_manifest_is_refused(lbd, capsys):
    (lbd / MANIFEST).write_text('{"mine": true}\n')
    before = snapshot(lbd)
    code, err = leaderboard(capsys, "--results", str(FIXTURE), "--out", str(lbd), "--no-plots")
    assert_one_line_refusal(code, err, "not an irl-bench manifest")
    assert snapshot(lbd) == before


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_force_replaces_them(lbd, capsys):
    shutil.copy(FIXTURE, lbd / "reproduction.csv")
    (lbd / "fig2a.png").write_bytes(b"x\n")
    (lbd / "README.md").write_text("# mine\n")
    argv = ["--results", str(lbd / "reproduction.csv"), "--out", str(lbd), "--no-plots"]
    code, err = leaderboard(capsys, *argv, "--force")
    assert code == 0, err
    assert not (lbd / "fig2a.png").exists()
    assert (lbd / "README.md").read_text().startswith("<!-- generated by irl-bench")
    # the input was read before it was replaced: the board holds its rows
    assert len(pd.read_csv(lbd / "summary.csv")) == 15


@pytest.mark.slow  # over a second: the default suite stays under 90 s
def test_user_files_under_other_names_are_never_touched(lbd, capsys):
    (lbd / "NOTES.md").write_text("notes\n")
    (lbd / "data.csv").write_text("a,b\n1,2\n")
    (lbd / "fig2a.jpg").write_bytes(b"jpeg")
    code, err = leaderboard(
        capsys, "--results", str(FIXTURE), "--out", str(lbd), "--no-plots", "--force"
    )
    assert code == 0, err
    assert (lbd / "data.csv").read_text() == "a,b\n1,2\n"
    assert (lbd / "fig2a.jpg").read_bytes() == b"jpeg"


# --------------------------------------------------------------------------- the marks


@pytest.mark.slow  # seconds of CPU: the default suite stays under 90 s
def test_every_file_written_carries_a_mark_a_reader_can_check(tmp_path):
    written = write_leaderboard([FIXTURE], tmp_path, n_boot=50)
    manifest = read_manifest(tmp_path)
    assert manifest is not None
    names = {p.name for p in written.files}
    assert set(manifest) == names
    assert any(n.endswith(".png") for n in names) and any(n.endswith(".pdf") for n in names)
    for path in written.files:
        assert is_marked(path, manifest), path.name
        mark = TEXT_MARKS.get(path.suffix)
        if mark is not None:  # the text formats also carry it in the file
            assert mark in path.read_bytes()[:1100], path.name
    # the CSV files read as before: no comment line
    for name in ("summary.csv", "statistics.csv", "improvement.csv", "reproduction.csv"):
        assert not (tmp_path / name).read_bytes().startswith(b"#")
        assert len(pd.read_csv(tmp_path / name)) > 0
    # an edited CSV is no longer irl_bench's
    (tmp_path / "summary.csv").write_text("protocol\nmine\n")
    assert not is_marked(tmp_path / "summary.csv", manifest)


@pytest.mark.slow  # seconds of CPU: the default suite stays under 90 s
def test_a_second_call_replaces_its_own_files_without_force(tmp_path, capsys):
    for _ in range(2):
        code, err = leaderboard(
            capsys, "--results", str(FIXTURE), "--out", str(tmp_path), "--no-plots"
        )
        assert code == 0, err
    assert json.loads((tmp_path / MANIFEST).read_text())["generator"] == "irl-bench leaderboard"


@pytest.mark.slow
def test_the_manifest_is_identical_for_identical_outputs(tmp_path):
    # the figures included: no PDF holds its creation date
    a = write_leaderboard([FIXTURE], tmp_path / "a", n_boot=50)
    b = write_leaderboard([FIXTURE], tmp_path / "b", n_boot=50)
    assert a.manifest.read_bytes() == b.manifest.read_bytes()
    assert any(p.name.startswith("profiles-") for p in a.files)


@pytest.mark.slow  # seconds of CPU: the default suite stays under 90 s
def test_while_files_move_the_manifest_lists_old_and_new_bytes(tmp_path, monkeypatch):
    write_leaderboard([FIXTURE], tmp_path, plots=False, n_boot=50)
    (tmp_path / "NOTES.md").write_text("new notes change README.md\n")
    real_replace = os.replace

    def replace(src, dst):
        if Path(dst).name == "README.md":
            raise KeyboardInterrupt  # a kill before the last move
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(KeyboardInterrupt):
        write_leaderboard([FIXTURE], tmp_path, plots=False, n_boot=50)
    monkeypatch.setattr(os, "replace", real_replace)
    manifest = read_manifest(tmp_path)
    assert manifest is not None
    for name in ("summary.csv", "README.md"):
        assert is_marked(tmp_path / name, manifest)
    # so the next call goes ahead without --force
    shutil.rmtree(next(tmp_path.glob(".leaderboard-staging-*")))
    write_leaderboard([FIXTURE], tmp_path, plots=False, n_boot=50)


# --------------------------------------------------------------------------- demos --plot


def _demos(tmp_path: Path, capsys) -> Path:
    out = tmp_path / "d.npz"
    code = cli_main(["demos", "--env", "Grid16-seed140", "--n", "5", "--out", str(out)])
    capsys.readouterr()
    assert code == 0
    return out


def test_demos_plot_refuses_a_png_it_did_not_write(tmp_path, capsys):
    data = _demos(tmp_path, capsys)
    figs = tmp_path / "figs"
    figs.mkdir()
    (figs / "state_visitation.png").write_bytes(b"my own picture")
    code = cli_main(["demos", "--show", str(data), "--plot", str(figs)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "state_visitation.png" in err, err
    assert "--overwrite" in err
    assert (figs / "state_visitation.png").read_bytes() == b"my own picture"
    assert not (figs / "expert_competence.png").exists()


@pytest.mark.slow
def test_demos_plot_replaces_its_own_plots_and_marks_them(tmp_path, capsys):
    data = _demos(tmp_path, capsys)
    prefix = str(tmp_path / "p")
    for _ in range(2):
        assert cli_main(["demos", "--show", str(data), "--plot", prefix]) == 0
    for path in (tmp_path / "p_competence.png", tmp_path / "p_visitation.png"):
        assert png_marked(path), path
    assert not png_marked(data)


def test_the_plot_functions_refuse_unless_overwrite(tmp_path):
    from irl_bench.reports import viz

    target = tmp_path / "beta.png"
    target.write_bytes(b"\x89PNG\r\n\x1a\n not irl_bench's")
    beta = np.zeros((2, 16))
    with pytest.raises(ValueError, match="irl-bench did not write it"):
        viz.plot_expert_competence(beta, (4, 4), target)
    viz.plot_expert_competence(beta, (4, 4), target, overwrite=True)
    assert png_marked(target)
    assert PNG_KEY.encode() in target.read_bytes()[:4096]


# --------------------------------------------------------------------------- sweep --results


@pytest.mark.parametrize(
    "content",
    [b"name,age\nbob,3\n", b"# my notes\nhello\n", b"x"],
    ids=["other-csv", "markdown", "one-byte"],
)
def test_sweep_never_appends_to_a_file_that_is_not_a_results_file(tmp_path, capsys, content):
    target = tmp_path / "mine.csv"
    target.write_bytes(content)
    code = cli_main(["sweep", "smoke", "--results", str(target)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "refusing to append" in err, err
    assert target.read_bytes() == content


def test_sweep_refuses_a_binary_results_file_in_one_line(tmp_path, capsys):
    target = tmp_path / "bin.csv"
    content = b"PK\x03\x04\x14\x00\r\x00\x08\x00" + np.random.default_rng(0).bytes(3000)
    target.write_bytes(content)
    try:
        code = cli_main(["sweep", "smoke", "--results", str(target)])
    finally:
        assert target.read_bytes() == content
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
