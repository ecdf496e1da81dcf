"""``wag.rerun_log.show_notebook`` in a real Jupyter kernel: a widget, local assets only."""

from __future__ import annotations

import json

import nbclient
import nbformat
import pytest
from rerun_runs import real_run

CELL = """\
from wag.rerun_log import show_notebook
v = show_notebook({path!r}, 640, 400, display=False)
v.display()
print(sum(len(b) for e, bufs in v._viewer._event_queue if e.get("type") == "rrd" for b in bufs))
"""


@pytest.mark.slow
def test_show_notebook_offline(tmp_path):
    path = tmp_path / "run.rrd"
    real_run(path, n_steps=4)
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell(CELL.format(path=str(path)))]
    nbclient.NotebookClient(nb, timeout=300, kernel_name="python3").execute()
    outputs = nb.cells[0].outputs
    widgets = [
        o for o in outputs if "application/vnd.jupyter.widget-view+json" in o.get("data", {})
    ]
    assert len(widgets) == 1, outputs
    text = json.dumps(nb)
    assert "app.rerun.io" not in text, "the viewer must not be fetched from the web"
    assert "Serving rerun notebook assets at http://127.0.0.1:" in text
    # the recording's bytes are queued for the widget (no browser here to take them)
    queued = int(
        [o for o in outputs if o.get("name") == "stdout"][-1]["text"].strip().splitlines()[-1]
    )
    assert queued > 0.5 * path.stat().st_size
