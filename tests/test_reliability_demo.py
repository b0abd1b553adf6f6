"""The demo (``make demo``) on a small benchmark: its description says what it does."""

import json

from torch_it2pf import MODEL_NAMES, demo


def test_demo_describes_its_split_and_writes_the_table(tmp_path, capsys):
    assert (
        demo.main(
            ["--episodes", "5", "--samples", "200", "--output", str(tmp_path), "--threads", "1"]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert (
        "5 episodes x 200 samples; fitted on episodes [0, 1, 2, 3], the last 1 ([4]) held out"
        in out
    )
    saved = json.dumps(json.loads((tmp_path / "synthetic_table.json").read_text()))
    assert all(name in saved and name in out for name in MODEL_NAMES)
    assert (tmp_path / "synthetic_table.md").read_text().count("|") > 20
