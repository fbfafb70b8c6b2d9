"""One bad demonstration in a folder is rejected by name; the rest are built (issue 15, item 3)."""

from __future__ import annotations

import json

import pytest

from bidexhd.cli.main import main
from bidexhd.demonstrations.format import save_demonstration
from factories import make_demo


def test_a_demonstration_with_a_non_mesh_file_is_rejected_by_name(tmp_path, capsys):
    folder = tmp_path / "demos"
    folder.mkdir()
    notes = tmp_path / "notes.txt"
    notes.write_text("not a mesh\n")
    for seed in range(2):
        save_demonstration(make_demo(seed=seed), folder / f"good{seed}.npz")
    save_demonstration(make_demo(seed=5, tool_mesh=f"file:{notes}"), folder / "bad_mesh.npz")
    out = tmp_path / "tasks.npz"
    assert main(["tasks", "build", "--source", "folder", "--folder", str(folder), "--out", str(out), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["tasks"] == 2
    [reason] = [r for r in result["rejected"] if "bad_mesh.npz" in r]
    assert f"field 'meta.tool_mesh': mesh 'file:{notes}' cannot be built" in reason and "notes.txt" in reason


@pytest.mark.parametrize("contents", ["empty", "all_bad"])
def test_a_folder_without_usable_demonstrations_is_an_error(tmp_path, capsys, contents):
    folder = tmp_path / "demos"
    folder.mkdir()
    if contents == "all_bad":
        (folder / "a.npz").write_text("text")
        (folder / "b.npz").write_bytes(b"")
    out = tmp_path / "tasks.npz"
    assert main(["tasks", "build", "--source", "folder", "--folder", str(folder), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and f"{folder}: field '--folder': " in err
    assert ("no demonstration .npz files" if contents == "empty" else "all 2 demonstration(s) rejected") in err
    assert not out.exists()


def test_a_build_where_every_demonstration_is_rejected_is_an_error(tmp_path, capsys):
    folder = tmp_path / "demos"
    folder.mkdir()
    (tmp_path / "notes.txt").write_text("not a mesh\n")
    save_demonstration(make_demo(tool_mesh=f"file:{tmp_path / 'notes.txt'}"), folder / "only.npz")
    out = tmp_path / "t.npz"
    assert main(["tasks", "build", "--source", "folder", "--folder", str(folder), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "no task could be built (1 demonstration(s) rejected; first: " in err
    assert "only.npz" in err and not out.exists()
