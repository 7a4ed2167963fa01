"""Small SUMO networks for tests, built with netgenerate (shared by the rules tests)."""

import subprocess
from pathlib import Path


def netgenerate(path: Path, *args: str) -> Path:
    import sumo

    exe = Path(sumo.SUMO_HOME) / "bin" / "netgenerate"
    subprocess.run([str(exe), *args, "-o", str(path)], check=True, capture_output=True)
    return path


def signalised_grid(directory: Path) -> Path:
    """A 3 x 3 grid with traffic lights at every junction, sidewalks, crossings, walking areas."""
    return netgenerate(directory / "grid.net.xml", "--grid", "--grid.number", "3",
                       "--grid.length", "100", "--tls.guess", "true", "--tls.guess.threshold",
                       "40", "--sidewalks.guess", "--crossings.guess", "--walkingareas")
