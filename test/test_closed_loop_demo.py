"""`make demo` end to end, tiny: four configurations through ROS, the table, the GIF."""

from __future__ import annotations

import torch
from PIL import Image

from seditor_ros import demo


def test_demo_prints_the_side_by_side_table_and_writes_a_gif(tmp_path, capsys) -> None:
    gif = tmp_path / "demo.gif"
    missing = tmp_path / "no_such.safetensors"  # the untrained fallback, with its note
    threads = torch.get_num_threads()
    try:
        code = demo.main([
            "--episodes", "2", "--max-steps", "25", "--checkpoint", str(missing),
            "--gif", str(gif),
        ])
    finally:
        torch.set_num_threads(threads)  # the demo runs with one, as the nodes do
    output = capsys.readouterr().out
    assert code == 0, output
    assert "NO TRAINED CHECKPOINT" in output
    rows = {
        line.split("  ")[0]: line.split()[-4:]
        for line in output.splitlines()
        if line.startswith(("UM ", "planner "))
    }
    assert set(rows) == {"UM + editor", "UM alone", "planner + editor", "planner alone"}
    for episodes, success, violations, length in rows.values():
        assert episodes == "2" and 0.0 <= float(success) <= 1.0
        assert float(violations) >= 0.0 and 0 < float(length) <= 25
    # The untrained UM stands still: every one of its episodes runs into the cap.
    assert rows["UM alone"][3] == "25.0"
    with Image.open(gif) as image:
        assert image.n_frames > 1
