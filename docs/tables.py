"""Print the README's results tables from the JSON files `crowdzoo eval --json` wrote into docs/results/.

    python docs/tables.py
"""

from __future__ import annotations

import json
from pathlib import Path

from crowdzoo.eval.metrics import format_table

HERE = Path(__file__).parent / "results"
ORDER = ["hicrowd", "mpc", "crowdattn", "orca", "sarl", "straight"]
NAMES = {"hicrowd": "HiCrowd (crowdzoo)", "mpc": "MPC", "crowdattn": "CrowdAttn", "orca": "ORCA", "sarl": "SARL",
         "straight": "Straight (floor)"}


def main() -> None:
    for ds in ("synthetic", "eth_ucy"):
        for st in ("online", "offline"):
            rows = {}
            n = None
            for p in ORDER:
                f = HERE / f"{p}_{ds}_{st}.json"
                if f.exists():
                    d = json.loads(f.read_text())
                    rows[NAMES[p]] = d["metrics"]
                    n = d["episodes"]
            if rows:
                print(format_table(rows, f"{ds}, {st} ({n} test episodes)"))
                print()


if __name__ == "__main__":
    main()
