"""Rewrite slfm_mujoco/docs/*.md and the figures from the committed *.json beside them.

No run: the tables and the figure are read from the committed study records
(slfm_mujoco.outputs.findings.committed_markdown, order_sweep_figure). Usage:
python scripts/findings_docs.py
"""

import json
from pathlib import Path

from slfm_mujoco.outputs.ablations import ablations_figure
from slfm_mujoco.outputs.findings import (
    committed_markdown,
    order_sweep_figure,
    steady_state_figure,
)
from slfm_mujoco.outputs.plotting import save_figure

DOCS = Path(__file__).resolve().parent.parent / "slfm_mujoco" / "docs"

for name, text in committed_markdown(DOCS).items():
    (DOCS / name).write_text(text)
    print(f"wrote {DOCS / name}")
sweep = json.loads((DOCS / "order_sweep.json").read_text())
print(f"wrote {save_figure(order_sweep_figure(sweep), DOCS / 'order_sweep.png')}")
steady = json.loads((DOCS / "fair_table2_steady.json").read_text())
print(f"wrote {save_figure(steady_state_figure(steady), DOCS / 'fair_table2_steady.png')}")
ablations = json.loads((DOCS / "ablations.json").read_text())
print(f"wrote {save_figure(ablations_figure(ablations), DOCS / 'ablations.png')}")
