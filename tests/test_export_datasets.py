"""Export of a GP-IT2PFL fitted on each shipped dataset: batch and streaming parity with the eager
model, checked in a fresh process that imports only torch."""

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import torch

from torch_it2pf.export import export_model
from torch_it2pf.registry import make_model
from torch_it2pf.training import DataConfig, DatasetConfig, SplitConfig, prepare_data

DATASETS = Path(__file__).resolve().parents[1] / "datasets"
SELECTIONS = {
    "hand_foot_ball": ("observation.leader_ee[x,y,z]", "observation.follower_ee[x,y,z]"),
    "hand_foot_block": ("observation.leader_ee[x,y,z]", "observation.follower_ee[x,y,z]"),
    "hand_foot_conveyor": ("observation.leader_ee[x,y,z]", "observation.follower_ee[x,y,z]"),
    "peg_transfer": ("observation.leader_ee[x,y,z,theta]", "observation.follower_ee[x,y,z,theta]"),
}
STEPS = 300

TORCH_ONLY = textwrap.dedent("""
    import json, sys
    import torch
    out = {}
    for name in sys.argv[1].split(","):
        module = torch.jit.load(f"{name}.pt")
        ref = torch.load(f"{name}_eager.pt", weights_only=True)
        x = ref["x"]
        batch = module(x.unsqueeze(0))[0]
        state = module.init_state(1)
        steps = []
        for t in range(x.shape[0]):
            y_t, state = module.step(x[t:t + 1], state)
            steps.append(y_t[0])
        out[name] = {"batch": float((batch - ref["y"]).abs().max()),
                     "stream": float((torch.stack(steps) - ref["y"]).abs().max()),
                     "names": list(module.output_names)}
    print(json.dumps(out))
    """)


def test_exports_of_models_fitted_on_each_shipped_dataset_match_eager(tmp_path):
    for name, (inputs, outputs) in SELECTIONS.items():
        data = prepare_data(
            DataConfig(
                dataset=DatasetConfig(str(DATASETS / name), f"torch-it2pf/{name}"),
                input=[inputs],
                output=[outputs],
                split=SplitConfig(train_episodes=[0, 1], test_episodes=[4]),
            )
        )
        train, test = data.part("train"), data.part("test")
        model = make_model("gp_it2pfl", gp_observations=64, gp_iterations=10)
        model.fit(train.x, train.y, data.dt, train.episode_index)
        model.metadata = data.metadata("gp_it2pfl")
        x = torch.as_tensor(test.x[:STEPS])
        torch.save(
            {"x": x, "y": model.predict(x, data.dt, causal=True)}, tmp_path / f"{name}_eager.pt"
        )
        export_model(model, tmp_path / f"{name}.pt")
    result = subprocess.run(
        [sys.executable, "-c", TORCH_ONLY, ",".join(SELECTIONS)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    deviations = json.loads(result.stdout)
    for name, (_, outputs) in SELECTIONS.items():
        assert deviations[name]["batch"] <= 1e-5, (name, deviations[name])
        assert deviations[name]["stream"] <= 1e-5, (name, deviations[name])
        assert deviations[name]["names"] == outputs.split("[")[1].rstrip("]").split(",")
