"""The demo (``make demo``): record, train, evaluate, print; and its synthetic variant."""

import json

from torch_it2pf import MODEL_NAMES, demo


def test_demo_records_trains_and_evaluates_on_a_held_out_episode(tmp_path, capsys):
    args = ["--episodes", "2", "--seed", "3", "--output", str(tmp_path)]
    assert demo.main(args) == 0
    out = capsys.readouterr().out
    assert "trained on episodes [0], tested on episode [1]" in out
    table = json.loads((tmp_path / "demo_table.json").read_text())
    assert set(table) == set(demo.DEMO_MODELS)
    assert all(0 < row["mean_axis_rmse"] < 0.1 for row in table.values())
    assert (tmp_path / "ball_seed3_2ep" / "meta" / "info.json").is_file()
    # a second run reuses the recording and gives the same table
    assert demo.main(args) == 0
    assert "reusing the recording" in capsys.readouterr().out
    again = json.loads((tmp_path / "demo_table.json").read_text())
    assert {k: v["mean_axis_rmse"] for k, v in again.items()} == {
        k: v["mean_axis_rmse"] for k, v in table.items()
    }


def test_synthetic_demo_describes_its_split_and_writes_the_table(tmp_path, capsys):
    args = ["--synthetic", "--synthetic_episodes", "5", "--samples", "200"]
    assert demo.main([*args, "--output", str(tmp_path), "--threads", "1"]) == 0
    out = capsys.readouterr().out
    assert (
        "5 episodes x 200 samples; fitted on episodes [0, 1, 2, 3], the last 1 ([4]) held out"
        in out
    )
    saved = json.dumps(json.loads((tmp_path / "synthetic_table.json").read_text()))
    assert all(name in saved and name in out for name in MODEL_NAMES)
    assert (tmp_path / "synthetic_table.md").read_text().count("|") > 20


def test_demo_errors_are_one_line(tmp_path, capsys):
    assert demo.main(["--episodes", "1", "--output", str(tmp_path)]) == 2
    assert "--episodes must be >= 2" in capsys.readouterr().err
