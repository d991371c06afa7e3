"""Run a benchmark under another code base in the same session: the baseline it compares to.

``--baseline-ref REF`` of the speed benchmarks exports the ``src/`` tree of git revision ``REF`` (a commit,
branch or tag of this repository) into a temporary directory and re-runs the benchmark script itself in a
subprocess with that tree first on ``PYTHONPATH``, so both code bases are measured on the same machine, in
the same minutes, under the same load.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent


def export_ref(ref: str) -> Path:
    """The ``src/`` directory of revision ``ref``, exported once per commit into the temporary directory."""
    sha = subprocess.run(["git", "rev-parse", "--verify", f"{ref}^{{commit}}"], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout.strip()
    dest = Path(tempfile.gettempdir()) / f"narmax-baseline-{sha[:12]}"
    if not (dest / "src" / "narmax").is_dir():
        dest.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(["git", "archive", sha, "src"], cwd=ROOT, check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return dest / "src"


def run_baseline(ref: str, script: str, argv: list[str]) -> dict[str, Any]:
    """Run ``script`` with ``argv`` (plus ``--json``) under revision ``ref``; return its JSON report.

    The script's output is passed through, so the baseline's own lines are visible too.
    """
    src = export_ref(ref)
    with tempfile.NamedTemporaryFile(suffix=".json", delete=False) as fh:
        out = fh.name
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(src), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    print(f"--- baseline: {ref} ({src}) ---", flush=True)
    subprocess.run([sys.executable, script, *argv, "--json", out], check=True, env=env)
    print(f"--- end of baseline {ref} ---", flush=True)
    with open(out, encoding="utf-8") as fh:
        report = json.load(fh)
    os.unlink(out)
    return report


def strip_option(argv: list[str], name: str, has_value: bool = True) -> list[str]:
    """``argv`` without option ``name`` (and its value)."""
    out, skip = [], False
    for a in argv:
        if skip:
            skip = False
            continue
        if a == name:
            skip = has_value
            continue
        if a.startswith(name + "="):
            continue
        out.append(a)
    return out
