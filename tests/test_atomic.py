"""brrt.atomic.atomic_directory: a stage's output folder is replaced whole on success and left as it was on error."""

from __future__ import annotations

import pytest

from brrt.atomic import atomic_directory


def _tree(path) -> dict[str, str]:
    return {str(p.relative_to(path)): p.read_text() for p in sorted(path.rglob("*")) if p.is_file()}


def test_success_replaces_the_folder_whole(tmp_path):
    out = tmp_path / "out"
    (out / "sub").mkdir(parents=True)
    (out / "stale.txt").write_text("from the last run")
    (out / "sub" / "a.txt").write_text("old")
    with atomic_directory(out) as tmp:
        assert tmp.parent == tmp_path and tmp != out and tmp.is_dir()
        (tmp / "sub").mkdir()
        (tmp / "sub" / "a.txt").write_text("new")
        assert _tree(out) == {"stale.txt": "from the last run", "sub/a.txt": "old"}  # untouched until the end
    assert _tree(out) == {"sub/a.txt": "new"}  # the stale file went with the old folder
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no temporary or .old folder left


def test_an_error_leaves_the_old_folder_and_no_partial_output(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "result.txt").write_text("the last good run")
    with pytest.raises(RuntimeError, match="stage failed"):
        with atomic_directory(out) as tmp:
            (tmp / "result.txt").write_text("half written")
            raise RuntimeError("stage failed")
    assert _tree(out) == {"result.txt": "the last good run"}
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_an_error_on_a_first_run_leaves_nothing(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        with atomic_directory(tmp_path / "deep" / "out") as tmp:
            (tmp / "x").write_text("partial")
            raise KeyboardInterrupt
    assert list((tmp_path / "deep").iterdir()) == []


def test_a_symlink_is_written_through_and_a_non_regular_target_is_never_replaced(tmp_path):
    import errno
    import os

    from brrt.atomic import atomic_directory, atomic_write_text

    target = tmp_path / "data" / "f.txt"
    target.parent.mkdir()
    target.write_text("old")
    link = tmp_path / "link.txt"
    link.symlink_to(target)
    assert atomic_write_text(link, "new") == link
    assert link.is_symlink() and target.read_text() == "new"
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(OSError) as info:
        atomic_write_text(fifo, "x")
    assert info.value.errno == errno.EEXIST and "not a regular file" in str(info.value) and fifo.is_fifo()
    with pytest.raises(OSError, match="a folder"):
        atomic_write_text(tmp_path / "data", "x")
    with pytest.raises(OSError, match="not a folder"), atomic_directory(target):
        pytest.fail("a file is not replaced by a folder")
    assert target.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data", "fifo", "link.txt"]  # no temporary left behind


def test_a_failed_write_names_the_file_asked_for_and_leaves_nothing(tmp_path, monkeypatch):
    import os

    from brrt.atomic import atomic_write_text

    monkeypatch.setattr(os, "fsync", lambda fd: (_ for _ in ()).throw(OSError(28, "No space left on device")))
    with pytest.raises(OSError) as info:
        atomic_write_text(tmp_path / "r.json", "x")
    assert (info.value.errno, info.value.filename) == (28, str(tmp_path / "r.json"))
    assert list(tmp_path.iterdir()) == []


def test_read_json_names_the_file_and_says_what_is_wrong(tmp_path):
    from brrt.atomic import atomic_write_json, read_json
    from brrt.errors import BrrtInputError

    path = atomic_write_json(tmp_path / "doc.json", {"b": [1, 2.5], "a": None})
    assert read_json(path) == {"a": None, "b": [1, 2.5]}
    missing = tmp_path / "none.json"
    with pytest.raises(BrrtInputError) as info:
        read_json(missing)
    assert str(info.value) == f"{missing}: file not found"
    with pytest.raises(BrrtInputError) as info:
        read_json(missing, missing="missing; run the synth_scenes stage first")
    assert str(info.value) == f"{missing}: missing; run the synth_scenes stage first"
    bad = tmp_path / "bad.json"
    bad.write_text("{\"a\": ", encoding="utf-8")
    with pytest.raises(BrrtInputError, match=r"bad\.json: not valid JSON \(Expecting value") as info:
        read_json(bad)
    assert "; " not in str(info.value).split(")")[-1]  # no remedy unless one is given
    with pytest.raises(BrrtInputError, match=r"not valid JSON \(.*\); re-run synth_scenes$"):
        read_json(bad, remedy="re-run synth_scenes")
    bad.write_bytes(b"\xff\xfe{}")  # not UTF-8
    with pytest.raises(BrrtInputError, match=r"bad\.json: not valid JSON \(") as info:
        read_json(bad)
    assert isinstance(info.value.__cause__, UnicodeDecodeError)
    with pytest.raises(BrrtInputError) as info:
        read_json(tmp_path)
    assert str(info.value) == f"{tmp_path}: is a folder, not a JSON file"
    with pytest.raises(BrrtInputError) as info:
        read_json(tmp_path, remedy="re-run synth_scenes")
    assert str(info.value) == f"{tmp_path}: is a folder, not a JSON file; re-run synth_scenes"


def test_read_json_says_a_path_through_a_file(tmp_path):
    from brrt.atomic import read_json
    from brrt.errors import BrrtInputError

    plain = tmp_path / "synth_scenes"
    plain.write_text("not a folder", encoding="utf-8")
    with pytest.raises(BrrtInputError) as info:
        read_json(plain / "problems.json", missing="missing; run the synth_scenes stage first")
    assert str(info.value) == f"{plain / 'problems.json'}: {plain} is a file, not a folder"
    with pytest.raises(BrrtInputError) as info:
        read_json(plain / "scenes" / "grid.json", remedy="re-run synth_scenes")  # the first file on the path
    assert str(info.value) == f"{plain / 'scenes' / 'grid.json'}: {plain} is a file, not a folder; re-run synth_scenes"
    assert isinstance(info.value.__cause__, NotADirectoryError)


def test_read_json_says_a_file_it_may_not_read(tmp_path, monkeypatch):
    # The tests run as root here and in CI, where file modes do not bind: the OS's error is raised by hand.
    import errno
    import pathlib

    from brrt.atomic import atomic_write_json, read_json
    from brrt.errors import BrrtInputError

    path = atomic_write_json(tmp_path / "doc.json", {"a": 1})

    def denied(self, *args, **kwargs):
        raise PermissionError(errno.EACCES, "Permission denied", str(self))

    monkeypatch.setattr(pathlib.Path, "read_text", denied)
    with pytest.raises(BrrtInputError) as info:
        read_json(path)
    assert str(info.value) == f"{path}: cannot be read (Permission denied)"
    assert isinstance(info.value.__cause__, PermissionError)


def test_read_json_names_a_loop_of_links(tmp_path):
    from brrt.atomic import read_json
    from brrt.errors import BrrtInputError

    loop = tmp_path / "doc.json"
    loop.symlink_to(loop)
    with pytest.raises(BrrtInputError) as info:
        read_json(loop)
    assert str(info.value).startswith(f"{loop}: cannot be read (") and "symbolic links" in str(info.value)
    assert isinstance(info.value.__cause__, OSError)
