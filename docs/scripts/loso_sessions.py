"""Per held-out session: MAE, the constant's, their ratio and the 80 % interval's
coverage, from run directories' metrics.json (host.train's, or heading_loso_variant's).

    python docs/scripts/loso_sessions.py RUN [RUN ...]
"""

import json
import sys


def line(name: str, scores: dict, constant: dict) -> str:
    mae, const = scores["mae_cm"]["value"], constant["mae_cm"]["value"]
    cover = scores.get("interval_coverage", {}).get("value", float("nan"))
    return (f"{name}: MAE {mae:.1f} cm, constant {const:.1f}, ratio {mae / const:.2f}, "
            f"80 % coverage {cover:.1%}")


for run in sys.argv[1:]:
    m = json.load(open(f"{run}/metrics.json"))
    print(f"{run} (heading used: {m.get('heading', {}).get('used')})")
    print("  " + line("pooled", m["overall"], m["constant"]))
    for name, scores in m["sessions"].items():
        print("  " + line(name, scores, m["sessions_constant"][name]))
