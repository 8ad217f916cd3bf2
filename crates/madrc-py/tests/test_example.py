"""The example script (Figure 6 with matplotlib) runs and draws the paper's run."""
import os
import subprocess
import sys

import madrc

HERE = os.path.dirname(os.path.abspath(__file__))


def test_figure6_script(tmp_path):
    out = tmp_path / "figure6.png"
    p = subprocess.run(
        [sys.executable, os.path.join(HERE, "..", "examples", "figure6.py"), str(out)],
        capture_output=True, text=True, timeout=300,
    )
    assert p.returncode == 0, p.stderr
    rms = madrc.simulate(madrc.Scenario.paper(), record=False).summary["rms_error"]
    assert f"rms_error {rms:.6e} m" in p.stdout
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20000
