"""Golden impacts: a few committed DEM impacts whose stored outputs the declared model version promises.

Each entry names a row of a committed store (its inputs and packing seed) and keeps the record this model version
makes of it (`database.runner.parse_result` of the impact's JSON: fragment masses, radii, velocities, energies,
steps, stop reason), exact to the bit; when the store is of the same model version, that is the store's record. `tests/core/test_golden_impacts.py` re-runs them; any changed output means the
physics changed, so rockfrag.model_version.MODEL_VERSION must be bumped.

    python -m tests.core.golden --record     # re-run the impacts and rewrite golden_impacts.json

The rows are database v2 test-store impacts picked to be cheap (6-9 CPU s each under dem-2) and to span the
outcomes there: a shattered block, a partly broken one, a grazing near-intact one (incidence 19 degrees) and an
intact one.
"""
from __future__ import annotations

import argparse
import json
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from database import runner
from database.spec import Point
from database.store import load_records
from rockfrag.files import write_json_atomic
from rockfrag.model_version import MODEL_VERSION
from rockfrag.quantities import canonical_keys

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = Path(__file__).with_name("golden_impacts.json")
SOURCE_STORE = "database/data/v2/v2_test.h5"
ROWS = (62, 47, 195, 182)       # 505, 69, 2 and 1 fragments
NOT_COMPARED = ("wall_time_s",)  # the impact's own timing


def comparable(result: dict, settings: dict | None = None) -> dict:
    """The outputs that must not change; the recorded parameters with their names' one spelling (records of
    older checkouts spell some the old way: rockfrag.quantities). settings: keep only these recorded settings
    (a golden record's: a setting the scene gained since, run at its default, is not compared)."""
    out = {k: v for k, v in result.items() if k not in NOT_COMPARED}
    recorded = canonical_keys(json.loads(out["parameters"]))
    if settings is not None:
        recorded = {k: v for k, v in recorded.items() if k in settings}
    out["parameters"] = json.dumps(recorded, sort_keys=True)
    return out


def load() -> dict:
    return json.loads(GOLDEN.read_text())


def point(entry: dict) -> Point:
    return Point(index=entry["row"], seed=entry["seed"], values=entry["inputs"])


def run(entries: list[dict], workers: int = 2) -> list[dict]:
    """The records of re-running `entries` with this checkout's impact scene."""
    command = runner.ImpactCommand.from_text(repo=ROOT)
    with ThreadPoolExecutor(workers) as pool:
        return list(pool.map(lambda e: runner.run_point(point(e), command), entries))


def record() -> None:
    """Take the rows from the committed store, re-run them, and write them with the re-run's outputs."""
    stored = load_records(ROOT / SOURCE_STORE)
    entries = [{"store": SOURCE_STORE, "row": i, "seed": stored[i]["seed"], "inputs": stored[i]["inputs"]}
               for i in ROWS]
    for e, rec in zip(entries, run(entries)):
        if rec["status"] != "ok":
            raise SystemExit(f"row {e['row']}: {rec['error']}")
        e["result"] = comparable(rec["result"])
        e["cpu_time_s"] = round(rec["cpu_time_s"], 1)
        same = e["result"] == comparable(stored[e["row"]]["result"])
        print(f"row {e['row']}: {e['result']['n_fragments']} fragments, {e['cpu_time_s']} CPU s, "
              f"{'identical to' if same else 'DIFFERENT from'} the store's record")
    write_json_atomic(GOLDEN, {"model_version": MODEL_VERSION, "impacts": entries}, indent=1)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--record", action="store_true", help="re-run the golden impacts and rewrite their outputs")
    if ap.parse_args().record:
        record()
