import os

import pytest

from jaxheat.core.io import atomic_write, table_text, write_table


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temp_file(tmp_path):
    path = tmp_path / "table.csv"
    write_table(path, [{"a": 1, "b": 2}])
    before = path.read_text()

    def broken(fh):
        fh.write(b"half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write(path, broken)
    assert path.read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["table.csv"]


def test_written_files_get_the_usual_permissions(tmp_path):
    umask = os.umask(0o022)
    try:
        path = write_table(tmp_path / "t.json", [{"a": 1}])
    finally:
        os.umask(umask)
    assert oct(path.stat().st_mode & 0o777) == oct(0o644)


def test_tables_in_every_format_and_a_clear_error_for_others(tmp_path):
    rows = [{"x": 1, "y": "a"}, {"x": 2, "y": "b"}]
    assert table_text(rows, "csv").splitlines() == ["x,y", "1,a", "2,b"]
    assert table_text(rows, "md").splitlines()[2] == "| 1 | a |"
    with pytest.raises(ValueError, match=r"\.csv, \.json, \.md"):
        write_table(tmp_path / "t.txt", rows)
