"""The command line, as a user types it."""

import json

import pytest

from bidexhd.cli.main import build_parser, main

COMMANDS = [["quickstart"], ["data", "list"], ["data", "show"], ["data", "export"], ["tasks", "build"],
            ["tasks", "list"], ["tasks", "show"]]


@pytest.mark.parametrize("command", COMMANDS, ids=" ".join)
def test_every_command_has_help(command, capsys):
    with pytest.raises(SystemExit) as exit_info:
        build_parser().parse_args([*command, "--help"])
    assert exit_info.value.code == 0
    assert "usage: bidexhd" in capsys.readouterr().out


def test_data_list_grab_json(capsys):
    assert main(["data", "list", "--source", "grab", "--json"]) == 0
    clips = json.loads(capsys.readouterr().out)["clips"]
    assert len(clips) == 94 and sum(c["passes_filter"] for c in clips) == 79


@pytest.mark.slow
def test_build_list_show_one_group(tmp_path, capsys):
    out = tmp_path / "tasks.npz"
    assert main(["tasks", "build", "--group", "(pour, vessel, vessel)", "--out", str(out), "--json"]) == 0
    built = json.loads(capsys.readouterr().out)
    assert built["tasks"] == 8 and [g["group"] for g in built["groups"]] == [["pour", "vessel", "vessel"]]
    assert main(["tasks", "list", str(out), "--split", "train", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)["tasks"]
    assert len(listed) == 6 and all(t["split"] == "train" for t in listed)
    task_id = listed[0]["task_id"]
    assert main(["tasks", "show", task_id, "--taskset", str(out), "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert shown["task_id"] == task_id and len(shown["tool_grasp_centre"]) == 3
    assert main(["tasks", "show", task_id, "--taskset", str(out)]) == 0
    assert "tool_asset" in capsys.readouterr().out


def test_data_show_and_errors(tmp_path, capsys):
    out = tmp_path / "mug.npz"
    assert main(["data", "export", "--source", "grab", "--clip", "mug_lift", "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["data", "show", str(out)]) == 0
    text = capsys.readouterr().out
    assert "mug_lift+mug_lift@rest" in text and "GRAB: non-commercial" in text
    assert main(["data", "show", str(tmp_path / "missing.npz")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["tasks", "list", str(tmp_path / "none.npz")]) == 2
    assert "no such task set" in capsys.readouterr().err
