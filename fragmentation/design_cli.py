"""The `design` command: a space-filling database spec over the input box, or the next active-learning batch
as specs the database runs today (fragmentation.design). Specs are checked with database.spec.parse_spec
before they are written, so a file that would be refused is never left behind."""
from __future__ import annotations

import argparse
import json
import tomllib
from pathlib import Path

import numpy as np

from rockfrag.validation import InputError, check_integer

from .design import LOG_INPUTS, propose_batch, write_batch_specs
from .schema import INPUTS


def _template(path: Path) -> dict:
    if not path.is_file():
        raise InputError(f"--template {path}: no such file")
    text = path.read_text()
    try:
        return tomllib.loads(text) if path.suffix == ".toml" else json.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"--template {path}: not a TOML/JSON spec ({exc})") from None


def _check_spec(data: dict, where: str) -> None:
    from database.spec import SpecError, parse_spec
    try:
        parse_spec(data)
    except SpecError as exc:
        raise InputError(f"{where}: the database would refuse this spec: {exc}") from None


def _toml_value(v: object) -> str:
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v)


def to_toml(data: dict, comment: str) -> str:
    """A spec dict (two levels of tables at most, as database specs are) as TOML text."""
    lines = [f"# {c}" for c in comment.splitlines()]
    lines += [f"{k} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for k, v in data.items():
        if not isinstance(v, dict):
            continue
        flat = {a: b for a, b in v.items() if not isinstance(b, dict)}
        if flat or not v:
            lines += ["", f"[{k}]"] + [f"{a} = {_toml_value(b)}" for a, b in flat.items()]
        for a, b in v.items():
            if isinstance(b, dict):
                lines += ["", f"[{k}.{a}]"] + [f"{c} = {_toml_value(d)}" for c, d in b.items()]
    return "\n".join(lines) + "\n"


def space_filling_spec(template: dict, n: int, design: str, seed: int) -> dict:
    """The template's fixed values and varied ranges, as a Sobol/LHS design with one packing seed per impact
    (seed policy per_point) and the moduli and strengths on a log scale."""
    varied = {}
    for k, ax in template.get("varied", {}).items():
        if "low" in ax and "high" in ax:
            lo, hi = ax["low"], ax["high"]
        elif "levels" in ax:
            lo, hi = min(ax["levels"]), max(ax["levels"])
        else:
            raise InputError(f"--template varied.{k}: needs low/high or levels")
        varied[k] = {"low": lo, "high": hi, "scale": "log" if k in LOG_INPUTS else "linear"}
    missing = [k for k in INPUTS if k not in varied]
    if missing:
        raise InputError(f"--template: the seven inputs must be varied; missing {', '.join(missing)}")
    name = f"{template.get('name', 'design')}-{design}{n}"
    return {"name": name, "description": f"{design} design of {n} impacts over the template's ranges, "
                                         "each impact its own packing seed",
            "design": {"kind": design, "n_samples": n, "seed": seed},
            "seed": {"policy": "per_point", "value": int(template.get("seed", {}).get("value", 1))},
            "fixed": dict(template.get("fixed", {})), "varied": varied}


def run_design(args: argparse.Namespace) -> str:
    template = _template(args.template)
    check_integer("--n", args.n, 1)
    check_integer("--seed", args.seed, 0)
    if args.kind == "space-filling":
        if args.design == "sobol" and args.n & (args.n - 1):
            raise InputError(f"--n = {args.n}: a Sobol design needs a power of 2 (e.g. {1 << args.n.bit_length()})")
        spec = space_filling_spec(template, args.n, args.design, args.seed)
        _check_spec(spec, str(args.out))
        args.out.parent.mkdir(parents=True, exist_ok=True)
        text = (to_toml(spec, f"Written by `python -m fragmentation design space-filling` from {args.template.name}.")
                if args.out.suffix == ".toml" else json.dumps(spec, indent=1) + "\n")
        args.out.write_text(text)
        return f"wrote {args.out} ({args.n} impacts, {args.design})"
    from .dataset import read_database
    from .model import load_model
    from .train import read_datasets
    if args.model is None or not args.database:
        raise InputError("design next-batch needs --model (the current resample model) and --database (its stores)")
    model = load_model(args.model)
    train = read_datasets(args.database, "--database")
    X = np.column_stack([train.X, train.ks_kn]) if len(model.inputs) > len(INPUTS) else train.X
    seeds = np.concatenate([read_database(p)["seed"].to_numpy() for p in args.database])
    first_seed = int(seeds.max()) + 1 + args.seed
    fixed = {k: v for k, v in template.get("fixed", {}).items() if k not in model.inputs}
    pts, scores = propose_batch(model, args.n, X, seed=args.seed)
    from .design import box_of_model
    box = box_of_model(model.metadata)
    paths = write_batch_specs(args.out, pts, box, fixed, args.name, first_seed)
    _check_spec(json.loads(paths[0].read_text()), str(paths[0]))
    return (f"wrote {len(paths)} point specs, points.csv and run_batch.sh to {args.out} (scores "
            f"{scores.max():.3g} … {scores.min():.3g}; packing seeds {first_seed} … {first_seed + len(paths) - 1})")
