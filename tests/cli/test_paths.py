"""snntd3_jax.paths: output paths checked before the work, one line per problem."""

import os

import pytest

from snntd3_jax.paths import file_problem, folder_problem


def test_missing_folders_are_created(tmp_path):
    assert folder_problem(tmp_path / "a" / "b") is None and (tmp_path / "a" / "b").is_dir()
    assert file_problem(tmp_path / "c" / "d" / "out.json") is None and (tmp_path / "c" / "d").is_dir()
    assert not (tmp_path / "c" / "d" / "out.json").exists()  # only the folder: the file is the caller's


def test_files_and_folders_in_the_wrong_place(tmp_path):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    assert folder_problem(a_file) == f"{a_file} is a file, not a folder"
    assert folder_problem(a_file / "below" / "deeper") == f"{a_file} is a file, not a folder"
    assert file_problem(tmp_path) == f"{tmp_path} is a folder, not a file"
    assert file_problem(a_file / "x.json") == f"{a_file} is a file, not a folder"
    assert file_problem(a_file) is None  # an existing file may be replaced


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes to read-only folders")
def test_read_only_folder(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        assert folder_problem(locked) == f"the folder {locked} is not writable"
        assert "cannot create" in folder_problem(locked / "new")
    finally:
        locked.chmod(0o700)
