"""docs/guide.md cannot rot: every fenced ``sh`` and ``python`` block runs, in order, and succeeds.

The blocks run in a scratch folder that stands for the project root: ``.venv`` there links to the running
environment and ``../shared/data`` is replaced by the shared data folder.  A section (``## …``) with a block that
needs the shared data is skipped as a whole when the folder is absent (its later blocks use the earlier ones'
outputs).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from conftest import SHARED_DATA

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "guide.md"
FENCE = re.compile(r"^```(\w+)\n(.*?)^```", re.M | re.S)


def sections() -> list[tuple[str, list[tuple[str, str]]]]:
    """(heading, [(language, code), ...]) per ``##`` section of the guide, in order (the preamble first)."""
    text = GUIDE.read_text(encoding="utf-8")
    parts = re.split(r"^## ", text, flags=re.M)
    out = []
    for i, part in enumerate(parts):
        heading = "preamble" if i == 0 else part.splitlines()[0]
        blocks = [(lang, code) for lang, code in FENCE.findall(part) if lang in ("sh", "bash", "python")]
        out.append((heading, blocks))
    return out


def test_the_guide_has_commands_for_every_part():
    text = GUIDE.read_text(encoding="utf-8")
    for command in ("narmax fit", "narmax predict", "narmax report", "narmax simulate", "narmax montecarlo"):
        assert command in text
    assert all(lang in ("sh", "python", "text") for lang, _ in FENCE.findall(text))


def test_every_block_of_the_guide_runs(tmp_path):
    root = tmp_path / "project"
    root.mkdir()
    (root / ".venv").symlink_to(Path(sys.prefix), target_is_directory=True)
    env = dict(os.environ, MPLBACKEND="Agg")
    ran, skipped = 0, []
    for heading, blocks in sections():
        needs_data = any("../shared/data" in code for _, code in blocks)
        if needs_data and not SHARED_DATA.is_dir():
            skipped.append(heading)
            continue
        for lang, code in blocks:
            code = code.replace("../shared/data", str(SHARED_DATA))
            if lang == "python":
                cmd = [sys.executable, "-c", code]
            else:
                cmd = ["bash", "-euo", "pipefail", "-c", code]
            done = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True, timeout=600)
            assert done.returncode == 0, f"{heading}: {code}\n{done.stdout}\n{done.stderr}"
            assert "Traceback" not in done.stderr, done.stderr
            ran += 1
    assert ran >= 5, (ran, skipped)
    if not skipped:
        for name in ("f16.html", "tanks.html", "tanks_test.json", "sim.html", "mc.json", "sim_history.png"):
            assert (root / "guide-output" / name).is_file(), name
