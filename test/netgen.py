"""Small SUMO networks for tests, built with netgenerate (shared by the rules tests)."""

import subprocess
from pathlib import Path


def netgenerate(path: Path, *args: str) -> Path:
    import sumo

    exe = Path(sumo.SUMO_HOME) / "bin" / "netgenerate"
    subprocess.run([str(exe), *args, "-o", str(path)], check=True, capture_output=True)
    return path
