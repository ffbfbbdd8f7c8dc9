"""Must-show 3: ``teachd demo`` starts its own daemon, teaches, shows progress and writes its plots; and
``teachd plot`` draws stored students from a running daemon."""

from __future__ import annotations

import json
import time

import pytest

from server.cli import main as teachd

testing = pytest.importorskip("clients.testing")

TINY = ["--levels", "4", "--eps", "-1,1", "--repeats", "1", "--budget", "12", "--pomcp-simulations", "50"]
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.mark.timeout(120)
def test_demo_with_a_tiny_budget_writes_its_plots(tmp_path, capsys):
    port = testing.free_port()
    t0 = time.perf_counter()
    assert teachd(["demo", "--out", str(tmp_path), "--port", str(port), *TINY]) == 0
    elapsed = time.perf_counter() - t0
    for name in ("demo.png", "demo_trajectories.png", "demo_proficiency.png"):
        data = (tmp_path / name).read_bytes()
        assert data.startswith(PNG) and len(data) > 10_000, name
    doc = json.loads((tmp_path / "demo.json").read_text())
    assert {r["teacher"] for r in doc["students"]} == {"incremental", "adaptive", "pomcp"}
    assert len(doc["students"]) == 6 and all(1 <= r["steps"] <= 12 for r in doc["students"])
    captured = capsys.readouterr()
    assert "Incremental [" in captured.err and "interactions" in captured.err  # live progress
    assert f"daemon at http://127.0.0.1:{port} " in captured.err
    assert "interactions to proficiency" in captured.out
    assert elapsed < 60


@pytest.mark.timeout(120)
def test_plot_draws_stored_students(tmp_path, capsys):
    with testing.local_server() as (url, key):
        assert teachd(["demo", "--url", url, "--key", key, "--out", str(tmp_path / "d"), *TINY]) == 0
        doc = json.loads((tmp_path / "d" / "demo.json").read_text())
        students = [r["student_id"] for r in doc["students"]]
        one, many = tmp_path / "one.png", tmp_path / "many.png"
        assert teachd(["plot", students[0], "--url", url, "--key", key, "--out", str(one)]) == 0
        assert teachd(["plot", *students, "--url", url, "--key", key, "--out", str(many), "--per",
                       "interactions"]) == 0
        assert teachd(["plot", "nobody", "--url", url, "--key", key, "--out", str(tmp_path / "x.png")]) == 2
    assert one.read_bytes().startswith(PNG) and many.read_bytes().startswith(PNG)
    assert "refused" in capsys.readouterr().err
