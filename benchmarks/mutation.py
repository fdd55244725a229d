"""Mutation score of the test suite on the physics modules: a small harness of our own.

Each mutant is one small change to one of the physics modules (an arithmetic operator
swapped, a comparison made strict or loose, a sign dropped, a constant changed, min for
max, and for or). The harness copies the repository tree to a scratch folder, writes the
mutated module there, and runs a fast selection of the default tests against it with
``pytest -x`` (stop at the first failure): first the tests of that module's physics
(``SELECTIONS``), then, for the survivors only, the other default tests that exercise it
(``SECOND_STAGE``). A mutant is *killed* when a test fails or the run exceeds its time
limit, and *survives* when both stages pass.

Why not mutmut: mutmut 3 rewrites every function of the mutated modules into a
trampoline that dispatches on an environment variable and runs the tests in its own
worker processes. Under ``jax.jit`` the trampolines are traced like the code they wrap,
but every mutant then recompiles the whole model in a fresh process anyway, so the
tool's speed-ups (forking a warm interpreter, running only the tests that cover the
mutated line) buy little here, and its coverage mapping does not see through the
compiled scans. A plain copy-and-run loop is easier to read and to trust.

The mutants are enumerated deterministically (module, position, operator) and a seeded,
module-stratified sample is run (``--sample``, default 40), since each mutant costs a
pytest run of about a minute on two cores. Known equivalent mutants (mutations that
cannot change any result, with the reason) are listed in ``EQUIVALENT`` and excluded
from the score. Results are appended to a JSON file as they come, so an interrupted run
resumes (``--out``, the same tree and selection).

Usage::

    python benchmarks/mutation.py --list                      # count the mutation sites
    git worktree add /tmp/mut_after HEAD
    python benchmarks/mutation.py --tree /tmp/mut_after --name mutation_after
    git worktree add /tmp/mut_before <older commit>
    python benchmarks/mutation.py --tree /tmp/mut_before --name mutation_before

Run it on a committed tree (a git worktree), not on a working copy with edits in
progress. The tree's physics modules must be those of this repository's HEAD (the
mutants are the same), only its tests may differ; the harness checks that.
"""

from __future__ import annotations

import argparse
import ast
import copy
import hashlib
import json
import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

REPO = Path(__file__).resolve().parents[1]
TREE = [REPO]  # the tree whose tests run (set by main)
MODULES = ("friction", "fan", "engine", "pressure", "driveline", "thermal", "metrics", "objectives")

# The fast selection per module: the tests of that physics, cheapest and most
# discriminating first (``-x`` stops at the first failure, so the order decides how long a
# killed mutant costs). The score is that of these selections, a lower bound on the
# default suite's (which runs them all and more).
_DRIVELINE = ("tests/test_friction_fan_pressure.py", "tests/test_metrics.py", "tests/test_reference.py", "tests/test_driveline.py")
_THERMAL = ("tests/test_thermal_independent.py", "tests/test_thermal.py")
_OBJECTIVES = ("tests/test_profiles.py", "tests/test_optimize.py")
SELECTIONS = {
    "friction": _DRIVELINE,
    "fan": _DRIVELINE,
    "engine": _DRIVELINE,
    "driveline": _DRIVELINE + ("tests/test_state.py",),
    "pressure": ("tests/test_friction_fan_pressure.py", "tests/test_ranges.py", "tests/test_boundary.py", "tests/test_profiles.py"),
    "thermal": _THERMAL,
    "metrics": _DRIVELINE + _THERMAL,
    "objectives": _OBJECTIVES,
}

# The second stage, for the survivors of the first only: the other default tests that
# exercise the module (the duty cycle's coasts live in driveline.py and thermal.py, the
# profile families in pressure.py), so that a survivor is one the default suite misses.
_WIDER = ("tests/test_cycle.py", "tests/test_transforms.py", "tests/test_properties.py")
SECOND_STAGE = {
    "friction": _WIDER,
    "fan": _WIDER,
    "engine": _WIDER,
    "driveline": _WIDER + ("tests/test_bad_inputs.py", "tests/test_schedule.py"),
    "pressure": ("tests/test_optimize.py", "tests/test_transforms.py", "tests/test_file_contents.py", "tests/test_schedule.py", "tests/test_state.py"),
    "thermal": _WIDER + ("tests/test_state.py",),
    "metrics": _WIDER + ("tests/test_profiles.py", "tests/test_state.py"),
    "objectives": ("tests/test_properties.py", "tests/test_reliability.py", "tests/test_transforms.py"),
}

# Mutants that cannot change any result, with the reason. Keyed by mutant id.
EQUIVALENT: dict[str, str] = {
    "pressure:411:101:1.0->2.0": "Bernstein.from_profile's starting point clipped to [0, 2] instead of [0, 1]: the first projected-gradient "
    "iteration clips it to [0, 1], and the least-squares problem is convex with a full-rank basis, so 2000 iterations reach the same fit",
    "driveline:243:26:Gt->GtE": "natural periods: an eigenvalue is dropped as a rigid-body mode when not above 1e-9 of the largest; the rigid mode "
    "is round-off (about 1e-13 of it) and the shaft modes are above 1e-3 of it, so > and >= never differ",
    "metrics:85:11:Add->Sub": "faces_and_lines' backward pass builds its zero as 0 + res, where res is the forward pass's residual, "
    "itself a zero scalar: 0 - 0 is the same zero",
    "thermal:434:41:Mult->Div": "cooling_factors' small-rate branch φ = Δt·(1 − 0.5·Δt·λ), mutated to Δt·(1 − 0.5·λ/Δt): it applies only where "
    "λ·Δt ≤ 1e-8, i.e. to the zero mode of the insulated-rim operator (λ = 0 up to round-off), where both give Δt",
    "driveline:346:40:Mult->Div": "the ideal engine's side acceleration 0.0 * w vs 0.0 / w in a coast: both 0 unless the engine speed is exactly 0, "
    "which an ideal engine never has (it holds its set speed, > 0 by validation)",
}

_SWAP_BIN = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult, ast.Pow: ast.Mult, ast.FloorDiv: ast.Div, ast.Mod: ast.Mult}
_SWAP_CMP = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt, ast.Eq: ast.NotEq, ast.NotEq: ast.Eq}
_SWAP_NAME = {"maximum": "minimum", "minimum": "maximum", "max": "min", "min": "max"}


def _skipped(node, parents) -> bool:
    """Code that is not physics: docstrings, messages, raises, asserts, annotations, __all__."""
    for p in parents:
        if isinstance(p, (ast.Raise, ast.Assert, ast.JoinedStr, ast.arg)):
            return True
        if isinstance(p, (ast.AnnAssign,)) and node is not p.value:
            return True
        if isinstance(p, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__" for t in p.targets):
            return True
        if isinstance(p, ast.Expr) and isinstance(p.value, ast.Constant) and isinstance(p.value.value, str):
            return True
        if isinstance(p, ast.keyword) and p.arg in ("msg", "message"):
            return True
    return False


def _sites(tree):
    """Yield (node, kind, label) for every mutable spot, in a fixed walk order."""

    def walk(node, parents):
        for child in ast.iter_child_nodes(node):
            yield child, parents + (node,)
            yield from walk(child, parents + (node,))

    for node, parents in walk(tree, ()):
        if _skipped(node, parents + (node,)):
            continue
        if isinstance(node, ast.BinOp) and type(node.op) in _SWAP_BIN:
            yield node, "binop", f"{type(node.op).__name__}->{_SWAP_BIN[type(node.op)].__name__}"
        elif isinstance(node, ast.Compare) and len(node.ops) == 1 and type(node.ops[0]) in _SWAP_CMP:
            yield node, "compare", f"{type(node.ops[0]).__name__}->{_SWAP_CMP[type(node.ops[0])].__name__}"
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            yield node, "neg", "drop-minus"
        elif isinstance(node, ast.BoolOp):
            yield node, "boolop", f"{type(node.op).__name__}->{'Or' if isinstance(node.op, ast.And) else 'And'}"
        elif isinstance(node, ast.Constant) and type(node.value) in (int, float) and not isinstance(parents[-1], ast.Subscript):
            yield node, "const", f"{node.value!r}->{_new_constant(node.value)!r}"
        elif isinstance(node, ast.Call):
            name = node.func.attr if isinstance(node.func, ast.Attribute) else getattr(node.func, "id", None)
            if name in _SWAP_NAME:
                yield node, "call", f"{name}->{_SWAP_NAME[name]}"


def _new_constant(v):
    if isinstance(v, int):
        return v + 1
    return 1.0 if v == 0.0 else v * 2.0


def _mutate(node, kind):
    """A mutated copy of ``node``."""
    new = copy.deepcopy(node)
    if kind == "binop":
        new.op = _SWAP_BIN[type(node.op)]()
    elif kind == "compare":
        new.ops = [_SWAP_CMP[type(node.ops[0])]()]
    elif kind == "neg":
        return new.operand
    elif kind == "boolop":
        new.op = ast.Or() if isinstance(node.op, ast.And) else ast.And()
    elif kind == "const":
        new.value = _new_constant(node.value)
    elif kind == "call":
        if isinstance(new.func, ast.Attribute):
            new.func.attr = _SWAP_NAME[new.func.attr]
        else:
            new.func.id = _SWAP_NAME[new.func.id]
    return new


class _Replace(ast.NodeTransformer):
    def __init__(self, target, replacement):
        self.target, self.replacement = target, replacement

    def generic_visit(self, node):
        for field, old in ast.iter_fields(node):
            if isinstance(old, list):
                for i, item in enumerate(old):
                    if item is self.target:
                        old[i] = self.replacement
                    elif isinstance(item, ast.AST):
                        self.generic_visit(item)
            elif old is self.target:
                setattr(node, field, self.replacement)
            elif isinstance(old, ast.AST):
                self.generic_visit(old)
        return node


def enumerate_mutants(root: Path = REPO) -> list[dict]:
    """Every mutant of the physics modules: id, module, line, what changes, and how."""
    out = []
    for mod in MODULES:
        path = root / "clutchjax" / f"{mod}.py"
        source = path.read_text()
        tree = ast.parse(source)
        for i, (node, kind, label) in enumerate(_sites(tree)):
            out.append(
                {
                    "id": f"{mod}:{node.lineno}:{node.col_offset}:{label}",
                    "module": mod,
                    "index": i,
                    "line": node.lineno,
                    "kind": kind,
                    "label": label,
                    "original": ast.get_source_segment(source, node) or ast.unparse(node),
                    "mutated": ast.unparse(_mutate(node, kind)),
                }
            )
    return out


def mutated_source(root: Path, mutant: dict) -> str:
    """The module's source with this one mutation (the module re-printed by ast.unparse)."""
    source = (root / "clutchjax" / f"{mutant['module']}.py").read_text()
    tree = ast.parse(source)
    node, kind, _ = list(_sites(tree))[mutant["index"]]
    new_tree = _Replace(node, _mutate(node, kind)).visit(tree)
    return ast.unparse(ast.fix_missing_locations(new_tree)) + "\n"


def sample(mutants: list[dict], n: int, seed: int) -> list[dict]:
    """A seeded sample of ``n`` mutants, stratified by module (proportional, at least one each)."""
    if n >= len(mutants):
        return list(mutants)
    rng = random.Random(seed)
    by_mod = {m: [x for x in mutants if x["module"] == m] for m in MODULES}
    share = {m: max(1, round(n * len(v) / len(mutants))) for m, v in by_mod.items() if v}
    picked = []
    for m, k in share.items():
        picked += rng.sample(by_mod[m], min(k, len(by_mod[m])))
    return sorted(picked, key=lambda x: (MODULES.index(x["module"]), x["index"]))


def _fingerprint(root: Path) -> str:
    h = hashlib.sha256()
    for mod in MODULES:
        h.update((root / "clutchjax" / f"{mod}.py").read_bytes())
    return h.hexdigest()[:16]


def _committed_fingerprint() -> str:
    """The physics modules' fingerprint at this repository's HEAD (the working copy may hold
    an edit in progress; run the harness on a committed tree, e.g. a git worktree)."""
    h = hashlib.sha256()
    for mod in MODULES:
        h.update(subprocess.run(["git", "show", f"HEAD:clutchjax/{mod}.py"], cwd=REPO, capture_output=True, check=True).stdout)
    return h.hexdigest()[:16]


def _copy_tree(src: Path, dst: Path):
    if dst.exists():
        shutil.rmtree(dst)
    ignore = shutil.ignore_patterns(".git", ".ci-venv", "__pycache__", "*.egg-info", "results", ".ipynb_checkpoints", "build")
    shutil.copytree(src, dst, ignore=ignore, symlinks=True)


def _run_tests(work: Path, selection, timeout_s: float, cache_dir: Path) -> tuple[str, float, str]:
    """Run the selection in ``work``; returns (outcome, seconds, last line)."""
    env = dict(os.environ, CLUTCHJAX_CACHE_DIR=str(cache_dir), PYTHONDONTWRITEBYTECODE="1")
    env["PYTHONPATH"] = str(work)
    present = [s for s in selection if (work / s).exists()]
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "--no-header", *present]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return "timeout", time.perf_counter() - t0, ""
    lines = [ln for ln in (proc.stdout + proc.stderr).strip().splitlines() if ln.strip()]
    last = lines[-1] if lines else ""
    failed = [ln for ln in lines if ln.startswith(("FAILED", "ERROR"))]
    outcome = "passed" if proc.returncode == 0 else "failed"
    return outcome, time.perf_counter() - t0, (failed[0] if failed else last)[:300]


def _save(path: Path, data: dict):
    from clutchjax.io.files import atomic_write_text

    atomic_write_text(path, json.dumps(data, indent=2) + "\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tree", type=Path, default=REPO, help="repository tree whose tests run against the mutants (default: this one)")
    ap.add_argument("--sample", type=int, default=40, help="number of mutants to run (seeded, stratified by module)")
    ap.add_argument("--seed", type=int, default=20261216)
    ap.add_argument("--name", default="mutation", help="result name: benchmarks/results/NAME.json")
    ap.add_argument("--timeout-factor", type=float, default=3.0, help="a mutant's time limit, in units of its unmutated selection's time (+ 60 s)")
    ap.add_argument("--list", action="store_true", help="count the mutation sites per module and exit")
    ap.add_argument("--only", nargs="*", help="run only these mutant ids (ID, or ID@INDEX for one of several mutants that share an id)")
    ap.add_argument(
        "--reuse",
        type=Path,
        help="an earlier result (another tree's tests): a mutant it killed is counted killed without a run when the file of the test that "
        "killed it, and tests/conftest.py, are byte-identical in both trees",
    )
    ap.add_argument("--reuse-tree", type=Path, help="the tree of the --reuse result (default: the one it names)")
    ap.add_argument("--first-stage-only", action="store_true", help="do not run the second stage for the survivors")
    ap.add_argument("--summarize", action="store_true", help="only rewrite the summary of the result file (after editing EQUIVALENT)")
    args = ap.parse_args(argv)

    tree = args.tree.resolve()
    TREE[0] = tree
    mutants = enumerate_mutants(tree)
    if args.list:
        for mod in MODULES:
            print(f"{mod:12s} {sum(m['module'] == mod for m in mutants):5d}")
        print(f"{'total':12s} {len(mutants):5d}")
        return 0
    if _fingerprint(tree) != _committed_fingerprint():
        print(f"the physics modules of {tree} differ from this repository's last commit; the mutants would not be the same", file=sys.stderr)
        return 2
    # an id can name more than one mutant (two operators of one expression that start at the same
    # column): ``--only ID@INDEX`` names one, a plain ID all of them
    wanted = set(args.only or ())
    chosen = [m for m in mutants if m["id"] in wanted or f"{m['id']}@{m['index']}" in wanted] if args.only else sample(mutants, args.sample, args.seed)
    out_path = REPO / "benchmarks" / "results" / f"{args.name}.json"
    key = {"tree_tests": _tests_fingerprint(tree), "physics": _fingerprint(tree), "selections": {k: list(v) for k, v in SELECTIONS.items()}, "seed": args.seed}
    done = {}
    if out_path.exists():
        old = json.loads(out_path.read_text())
        if old.get("key") == key:
            done = {r["id"]: r for r in old.get("mutants", [])}
            print(f"resuming: {len(done)} mutants already run", flush=True)

    if args.summarize:
        _write(out_path, key, done, chosen, len(mutants), done.get("__baseline__", {"seconds": {}}))
        print(json.dumps(json.loads(out_path.read_text())["summary"], indent=2))
        return 0
    if args.reuse:
        done.update(_reusable(args.reuse, tree, {m["id"] for m in chosen} - set(done), args.reuse_tree))
        if "__baseline__" not in done:  # the earlier tree's selection times, for the time limits only
            old_baseline = next((r for r in json.loads(args.reuse.read_text())["mutants"] if r["id"] == "__baseline__"), None)
            if old_baseline is not None:
                done["__baseline__"] = {**old_baseline, "reused_from": args.reuse.name}

    scratch = Path(tempfile.mkdtemp(prefix="clutchjax_mutation_"))
    work, cache = scratch / "work", scratch / "cache"
    try:
        _copy_tree(tree, work)
        baseline = done.get("__baseline__", {"id": "__baseline__", "seconds": {}})
        for sel in dict.fromkeys(SELECTIONS[m["module"]] for m in chosen):
            name = "+".join(Path(x).stem.removeprefix("test_") for x in sel)
            if name in baseline["seconds"]:
                continue
            outcome, secs, last = _run_tests(work, sel, 3600, cache)
            if outcome != "passed":
                print(f"the unmutated selection {name} does not pass: {last}", file=sys.stderr)
                return 1
            baseline["seconds"][name] = round(secs, 1)
            print(f"unmutated selection {name} passes in {secs:.0f} s", flush=True)
        done["__baseline__"] = baseline

        def selection(m):
            sel = SELECTIONS[m["module"]]
            return sel, args.timeout_factor * baseline["seconds"]["+".join(Path(x).stem.removeprefix("test_") for x in sel)] + 60

        for k, m in enumerate(chosen):
            if m["id"] in done:
                continue
            target = work / "clutchjax" / f"{m['module']}.py"
            original = target.read_text()
            target.write_text(mutated_source(tree, m))
            try:
                outcome, secs, last = _run_tests(work, *selection(m), cache)
            finally:
                target.write_text(original)
            done[m["id"]] = {**m, "outcome": outcome, "seconds": round(secs, 1), "caught_by": last if outcome != "passed" else None}
            status = "KILLED" if outcome != "passed" else "survived"
            print(f"[{k + 1}/{len(chosen)}] {status:8s} {secs:6.0f} s  {m['id']}  {m['original']!r} -> {m['mutated']!r}", flush=True)
            _write(out_path, key, done, chosen, len(mutants), baseline)
        for m in chosen:  # the second stage, for the first stage's survivors
            r = done[m["id"]]
            if args.first_stage_only or r["outcome"] != "passed" or "second_stage" in r or m["id"] in EQUIVALENT:
                continue
            target = work / "clutchjax" / f"{m['module']}.py"
            original = target.read_text()
            target.write_text(mutated_source(tree, m))
            try:
                outcome, secs, last = _run_tests(work, SECOND_STAGE[m["module"]], 3600, cache)
            finally:
                target.write_text(original)
            r["second_stage"] = {"outcome": outcome, "seconds": round(secs, 1), "caught_by": last if outcome != "passed" else None}
            if outcome != "passed":
                r["outcome"], r["caught_by"] = outcome, last
            print(f"second stage: {'KILLED' if outcome != 'passed' else 'survived':8s} {secs:6.0f} s  {m['id']}", flush=True)
            _write(out_path, key, done, chosen, len(mutants), baseline)
        _write(out_path, key, done, chosen, len(mutants), baseline)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    summary = json.loads(out_path.read_text())["summary"]
    print(json.dumps(summary, indent=2))
    return 0


def _reusable(path: Path, tree: Path, wanted: set, old_tree: Path | None = None) -> dict:
    """The kills of an earlier result that this tree's tests repeat: the killing test's file
    and conftest.py are the same bytes here and there (same test, same mutant, same outcome;
    the runs are deterministic). Each keeps ``reused_from``."""
    old = json.loads(path.read_text())
    old_root = old_tree or (Path(old["tree"]) if "tree" in old else None)
    out = {}
    for r in old["mutants"]:
        if r["id"] not in wanted or r.get("outcome") != "failed" or not r.get("caught_by"):
            continue
        test_file = r["caught_by"].split()[1].split("::")[0] if r["caught_by"].startswith(("FAILED", "ERROR")) else None
        if test_file is None or old_root is None:
            continue
        same = all(
            (old_root / f).exists() and (tree / f).exists() and (old_root / f).read_bytes() == (tree / f).read_bytes() for f in (test_file, "tests/conftest.py")
        )
        if same:
            out[r["id"]] = {**r, "reused_from": str(path.name)}
    print(f"reusing {len(out)} kills of {path.name} whose killing test is unchanged", flush=True)
    return out


def _tests_fingerprint(root: Path) -> str:
    h = hashlib.sha256()
    for p in sorted((root / "tests").glob("*.py")):
        h.update(p.name.encode() + p.read_bytes())
    return h.hexdigest()[:16]


def _write(path, key, done, chosen, n_sites, baseline):
    rows = [done[m["id"]] for m in chosen if m["id"] in done]
    equivalent = [r for r in rows if r["id"] in EQUIVALENT]
    scored = [r for r in rows if r["id"] not in EQUIVALENT]
    killed = [r for r in scored if r["outcome"] != "passed"]
    survivors = [r for r in scored if r["outcome"] == "passed"]
    summary = {
        "sites": n_sites,
        "sampled": len(chosen),
        "run": len(rows),
        "equivalent": len(equivalent),
        "killed": len(killed),
        "killed_by_timeout": sum(r["outcome"] == "timeout" for r in killed),
        "kills_reused": sum("reused_from" in r for r in killed),
        "survived": len(survivors),
        "score": round(len(killed) / len(scored), 4) if scored else None,
        "unmutated_selection_s": baseline["seconds"],
        "selections": {k: list(v) for k, v in SELECTIONS.items()},
        "second_stage": {k: list(v) for k, v in SECOND_STAGE.items()},
        "killed_in_second_stage": sum(r.get("second_stage", {}).get("outcome", "passed") != "passed" for r in killed),
        "survivors": [f"{r['id']}  {r['original']!r} -> {r['mutated']!r}" for r in survivors],
        "equivalent_mutants": {r["id"]: EQUIVALENT[r["id"]] for r in equivalent},
    }
    from _common import machine

    data = {"benchmark": path.stem, "machine": machine(), "tree": str(TREE[0]), "key": key, "summary": summary, "mutants": [baseline] + rows}
    _save(path, data)


if __name__ == "__main__":
    sys.exit(main())
