"""The paper's experiment, small: ``memsnav simulate --runs 2`` + ``memsnav evaluate``.

The full 10-drive experiment is ``bench/bench_paper.py``; this is the same path
on two shorter drives and three intervals.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from memsnav.cli import main
from replay.metrics import RmsRow, shape_checks

REPO = Path(__file__).resolve().parents[2]
VEHICLE = REPO / "replay" / "models" / "rga300ca-vehicle.toml"


def test_simulated_drives_show_the_papers_shape(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "paper.mcap"
    args = ["simulate", "-o", str(out), "--runs", "2", "--duration", "150"]
    assert main([*args, "--sensor-model", str(VEHICLE)]) == 0
    drives = sorted(tmp_path.glob("paper-run*.mcap"))
    assert len(drives) == 2
    capsys.readouterr()
    rc = main(
        [
            "evaluate",
            *map(str, drives),
            "--intervals",
            "1,10,60",
            "--json",
            "--sensor-model",
            "rga300ca-paper",
            "--workers",
            "2",
        ]
    )
    assert rc == 0
    results = json.loads(capsys.readouterr().out)["results"]
    assert len(results) == 9 and all(r["runs"] == 2 for r in results)
    rows = [RmsRow(**r, samples=1) for r in results]
    checks = {what: (ok, numbers) for what, ok, numbers in shape_checks(rows)}
    for model in ("paper-gm", "paper-ar", "full"):
        assert checks[f"{model}: horizontal RMS grows with the interval"][0], checks
    h = {(r.model, r.interval_s): r.rms_h_m for r in rows}
    # coasting 60 s between updates on the lab model drifts tens of metres, as in the paper
    assert h[("paper-ar", 60)] > 4 * h[("paper-ar", 1)]
    # the aids of "full" (compass, non-holonomic, standstill) hold it much closer
    assert h[("full", 60)] < h[("paper-ar", 60)] / 2
    # AR and GM: the same order (the paper: AR a few per cent better)
    assert h[("paper-ar", 60)] == pytest.approx(h[("paper-gm", 60)], rel=0.1)
