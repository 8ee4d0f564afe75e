"""Where a guarded evaluation's violations come from: the guard's tiers, from its metrics.

    python studies/guard_tiers.py runs/paper/stages/guard-*/eval runs/paper/stages/reference-covert+guard-*/eval

Every decision of a covert guard is decided by one step of its search (``policies/guard.py``
``TIERS``): the proposal kept, the cheapest combination under the budget (``margin``), the cheapest
under the bound itself (``bound``), and, with nothing under the bound, ``forming`` or
``recovering``. For each evaluation folder (its ``metrics.json``, written by every guarded
evaluation since 2026-12-22) this prints, over the steps after each episode's first covert step,
each tier's share of the steps and the violations it made. docs/log/guard.md quotes the figures.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("evals", nargs="+", help="evaluation folders holding metrics.json")
    args = parser.parse_args()
    tiers = None
    for folder in args.evals:
        path = Path(folder) / "metrics.json"
        if not path.exists():
            raise SystemExit(f"{path}: no metrics.json; give a guarded evaluation's folder")
        m = json.loads(path.read_text())
        by_tier = (m.get("guard") or {}).get("tiers")
        if not by_tier:
            raise SystemExit(f"{path}: no guard tiers (unguarded, or evaluated before 2026-12-22): re-evaluate it")
        if tiers is None:
            tiers = list(by_tier)
            print(f"{'evaluation':60s} {'success':>8s} {'viol.':>7s}  " + "  ".join(f"{t:>16s}" for t in tiers))
        cells = "  ".join(f"{100 * by_tier[t]['share_of_steps']:6.1f} % {by_tier[t]['violations']:5d} v" for t in tiers)
        after = m["violation_rate_after_first_covert"]  # null where no episode was ever covert
        label = path.parent.parent.name if path.parent.name.startswith("eval") else path.parent.name
        print(f"{label[-60:]:60s} {100 * m['success_rate']:6.1f} % "
              + (f"{100 * after:5.2f} %" if after is not None else f"{'—':>7s}") + f"  {cells}")
    print("cells: the tier's share of the steps after the first covert step, and its violations")


if __name__ == "__main__":
    main()
