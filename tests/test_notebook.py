"""examples/tour.ipynb runs headlessly from top to bottom (nbclient), its numbers hold, its viewer stops."""

from __future__ import annotations

import os
import re
from pathlib import Path

import nbformat
from nbclient import NotebookClient

import obr_pin

ROOT = Path(__file__).resolve().parents[1]


def test_tour_notebook_runs(tmp_path: Path) -> None:
    notebook = nbformat.read(ROOT / "examples" / "tour.ipynb", as_version=4)
    # a last cell of the test's own: the notebook's viewer.close() stopped the server it started
    notebook.cells.append(
        nbformat.v4.new_code_cell(
            "assert viewer.server_process is not None and viewer.server_process.poll() is not None"
        )
    )
    # the kernel imports the obr_pin under test (this process's), whatever the kernel's working directory
    source = str(Path(obr_pin.__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([source, *filter(None, [os.environ.get("PYTHONPATH")])])}
    client = NotebookClient(
        notebook, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    client.execute(env=env)

    text = "\n".join(
        output.get("text", "") for cell in notebook.cells if cell.cell_type == "code" for output in cell.outputs
    )
    assert float(re.search(r"FK\(IK\) tip error ([0-9.]+) nm", text).group(1)) < 1.0  # IK closes to 1e-13 m
    assert float(re.search(r"IK recovers theta to ([0-9.e+-]+) rad", text).group(1)) < 1e-9
    assert "crash: None" in text
    # the PD with gravity feed-forward follows the 1 s move: RMS errors measured 0.15-0.94 deg; 2 deg would
    # mean the loop or the feed-forward broke (the move itself spans up to 6.7 deg)
    rms = [float(v) for v in re.search(r"RMS tracking error \[deg\]: \[([^\]]+)\]", text).group(1).split()]
    assert len(rms) == 5 and max(rms) < 2.0, rms
    assert float(re.search(r"final tip miss ([0-9.]+) mm", text).group(1)) < 10.0  # measured 4.5 mm
    images = [
        o
        for cell in notebook.cells
        if cell.cell_type == "code"
        for o in cell.outputs
        if "image/png" in o.get("data", {})
    ]
    assert len(images) == 1  # the plot
    html = tmp_path / "tour.html"
    assert html.stat().st_size > 500_000 and "new MeshCat.Viewer" in html.read_text()
