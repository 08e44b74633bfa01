"""A stage script runs the pwtf of its own checkout, not an installed one.

DVC hashes a checkout's `pwtf/` as the stage's dependency; with a venv shared by two clones (an
editable install of one of them), `python stages/<stage>.py` in the other used to import the
installed clone's code, so cached outputs came from code DVC never hashed."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_stage_script_imports_its_own_checkout(tmp_path):
    clone = tmp_path / "other_clone"
    (clone / "stages").mkdir(parents=True)
    shutil.copy(ROOT / "stages" / "_stage.py", clone / "stages" / "_stage.py")
    pkg = clone / "pwtf"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("CHECKOUT = 'other_clone'\n")
    (pkg / "config.py").write_text(
        "def load_stage_config(*a):\n    pass\n\n\ndef project_root():\n    pass\n"
    )
    (pkg / "io.py").write_text("class StageError(Exception):\n    pass\n")
    (pkg / "paths.py").write_text("class ScenePaths:\n    pass\n")
    (clone / "stages" / "probe.py").write_text(
        "from _stage import run  # noqa: F401\nimport pwtf\nprint(pwtf.__file__, getattr(pwtf, 'CHECKOUT', ''))\n"
    )
    out = subprocess.run(
        [sys.executable, str(clone / "stages" / "probe.py")],
        capture_output=True,
        text=True,
        cwd=clone,
        check=True,
    ).stdout.split()
    assert Path(out[0]).resolve() == (pkg / "__init__.py").resolve(), out
    assert out[1] == "other_clone"


def test_every_stage_script_goes_through_stage_plumbing():
    for script in sorted((ROOT / "stages").glob("*.py")):
        if script.name == "_stage.py":
            continue
        text = script.read_text()
        first_pwtf = text.find("from pwtf")
        first_stage = min(i for i in (text.find("from _stage"), text.find("import _stage")) if i >= 0)
        assert first_stage < first_pwtf, f"{script.name} imports pwtf before _stage"
