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
    # the PD with gravity feed-forward follows the 1 s move: RMS errors measured 0.37-0.99 deg; 2 deg would
    # mean the loop or the feed-forward broke (without the feed-forward: up to 3.2 deg; the move spans up to 6.7 deg)
    rms = [float(v) for v in re.search(r"RMS tracking error \[deg\]: \[([^\]]+)\]", text).group(1).split()]
    assert len(rms) == 5 and max(rms) < 2.0, rms
    # tip miss measured 6.55 mm (friction against a PD without integral action, and the as-built geometry);
    # the run is seeded, so it moves only when the plant or the controller changes. 10 mm (1.6x) leaves
    # room for retuning the friction model, which sets most of the miss, and still catches a wrong target
    # or IK (centimetres); it does not catch a lost feed-forward (5.27 mm without it): the RMS bound does
    assert float(re.search(r"final tip miss ([0-9.]+) mm", text).group(1)) < 10.0
    images = [
        o
        for cell in notebook.cells
        if cell.cell_type == "code"
        for o in cell.outputs
        if "image/png" in o.get("data", {})
    ]
    assert len(images) == 1  # the plot
    # the saved page is in a temporary directory, not in examples/ (the kernel's directory here is tmp_path)
    html = Path(re.search(r"saved (\S+tour\.html) \(", text).group(1))
    assert html.stat().st_size > 500_000 and "new MeshCat.Viewer" in html.read_text()
    assert not html.is_relative_to(ROOT) and not html.is_relative_to(tmp_path), html
    assert not (ROOT / "examples" / "tour.html").exists() and list(tmp_path.iterdir()) == []
    # the page is shown inline from the file (it outlives the server), not as the live server's iframe
    shown = [
        o["data"]["text/html"]
        for c in notebook.cells
        if c.cell_type == "code"
        for o in c.outputs
        if "text/html" in o.get("data", {})
    ]
    assert len(shown) == 1 and shown[0].startswith("<iframe srcdoc=") and "new MeshCat.Viewer" in shown[0]
    assert viewer_url_absent(shown[0])


def viewer_url_absent(page: str) -> bool:
    """No address of the live server in the shown page: it cannot go blank when the server stops."""
    return re.search(r"src=\"?http://127\.0\.0\.1", page) is None
