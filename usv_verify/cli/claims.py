"""``usv-verify claims``: run (or list) the claims of the paper's scenarios and of scenario files."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from usv_verify.cli.common import UsageError, add_config, add_plugin, add_profile, add_scheduler

HELP = "run the claims and print a verdict table (unexpected verdicts first)"


def add_parser(sub) -> None:
    cl = sub.add_parser("claims", help=HELP)
    add_profile(cl)
    add_config(cl, "a scenario file (repeatable): its claims instead of the paper's")
    cl.add_argument("--only", default=None, metavar="PREFIX",
                    help="only claims whose id starts with PREFIX (comma-separated list allowed)")
    cl.add_argument("--tag", action="append", default=None, metavar="KEY:VALUE", type=_tag,
                    help="only claims carrying this tag (repeatable: every one; e.g. study:invariance, set:P_a1, "
                         "cost:expensive, group:theorem3; `--list` shows each claim's tags)")
    cl.add_argument("--json", action="store_true", help="one JSON document with every claim")
    cl.add_argument("--witness-dir", type=Path, metavar="DIR",
                    help="write each falsifying witness to DIR/<claim id>.json")
    cl.add_argument("--list", action="store_true", help="list the claims without running them")
    add_scheduler(cl)
    add_plugin(cl)


def _tag(text: str) -> str:
    key, sep, value = text.partition(":")
    if not sep or not key or not value or text != text.strip():
        raise argparse.ArgumentTypeError(f"--tag={text!r} must be KEY:VALUE, e.g. study:invariance or set:P_a1")
    return text


def select_tags(claims: list, tags: list[str] | None) -> list:
    """The claims carrying every tag of ``tags``; a usage error naming the key's known values when none does."""
    if not tags:
        return claims
    from usv_verify.claims.registry import TAG_KEYS
    for t in tags:
        if t.partition(":")[0] not in TAG_KEYS:
            raise UsageError(f"--tag {t!r}: unknown key {t.partition(':')[0]!r}; keys: {', '.join(TAG_KEYS)}")
    chosen = [c for c in claims if all(t in c.tags for t in tags)]
    if not chosen:
        key = next((t for t in tags if not any(t in c.tags for c in claims)), tags[-1]).partition(":")[0]
        known = sorted({v for c in claims for v in c.tag_values(key)})
        raise UsageError(f"--tag {' '.join(tags)} matches no claim; {key}: values here: {', '.join(known)}")
    return chosen


def available_claims(configs) -> list:
    """Every claim the tool can run for these inputs: the paper's registry, or the files' claims."""
    if configs:
        from usv_verify.cli.common import user_claims
        return user_claims(configs)
    from usv_verify.claims import REGISTRY
    return list(REGISTRY.values())


def select(claims: list, only: str | None) -> list:
    if only is None:
        return claims
    prefixes = [p.strip() for p in only.split(",") if p.strip()]
    chosen = [c for c in claims if any(c.id.startswith(p) for p in prefixes)]
    if not chosen:
        raise UsageError(f"--only {only!r} matches no claim; ids start with: "
                         f"{', '.join(sorted({c.id.split('.')[0].split('/')[0] for c in claims}))}")
    return chosen


def run(args) -> int:
    from usv_verify.cli.common import (Progress, budget_for, check_out_dir, load_configs, load_plugins, print_unexpected,
                                       run_context)
    configs = load_configs(args.config)
    budget = budget_for(args.profile)
    if args.witness_dir is not None:
        check_out_dir(args.witness_dir, "--witness-dir")
    load_plugins(args)
    claims = select_tags(select(available_claims(configs), args.only), args.tag)
    if args.list:
        for c in claims:
            print(f"{c.id:44s} {c.method.value:16s} {c.source:28s} {c.statement}  [{' '.join(c.tags)}]")
        return 0
    from usv_verify.cli.common import run_claims_here
    runs = run_claims_here(claims, run_context(args, budget, progress=None if args.json else Progress()), args)
    if args.witness_dir is not None:
        write_witnesses(runs, args.witness_dir)
    if args.json:
        print(json.dumps({"schema": "usv-verify.claims/1", "profile": budget.name, "counts": counts(runs),
                          "unexpected": [r.claim.id for r in runs if not r.matches_expected],
                          "claims": [r.to_json() for r in runs]}))
        return 0
    print_unexpected(runs, budget=budget)
    print(f"{'claim':44s} {'verdict':13s} {'strength':10s} {'expected':13s} summary")
    for r in runs:
        mark = "" if r.matches_expected else "  <- differs from expected"
        strength = r.result.strength.value if r.result.strength is not None else "-"
        print(f"{r.claim.id:44s} {r.result.verdict.value:13s} {strength:10s} {r.claim.expected.value:13s} "
              f"{r.result.summary}{mark}")
    print(f"profile {budget.name}: " + ", ".join(f"{v} {k}" for k, v in sorted(counts(runs).items())))
    return 0


def counts(runs) -> dict[str, int]:
    out: dict[str, int] = {}
    for r in runs:
        out[r.result.verdict.value] = out.get(r.result.verdict.value, 0) + 1
    return out


def write_witnesses(runs, folder: Path) -> None:
    from usv_verify.output.atomic import write_atomic
    from usv_verify.claims.session import witness_file_name, witness_text
    folder.mkdir(parents=True, exist_ok=True)
    for r in runs:
        if r.result.witness is not None:
            write_atomic(folder / witness_file_name(r.claim.id), witness_text(r))
