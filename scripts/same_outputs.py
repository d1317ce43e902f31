#!/usr/bin/env python3
"""Do two builds of `crawler` give the same outputs on every bundled topology?

Runs every topologies/*.toml with `simulate --method coupled`, `simulate --method lockstep`
and `run` (one process per segment) with a reference binary and a new one, then compares:

- trajectory.csv and events.csv byte for byte;
- summary.json key by key, except what differs between any two runs of one build
  (wall-clock times, pids, run ids, latencies, stale runs swept). Keys the new build adds
  are listed, not counted as differences; keys it drops are.

Usage:
    scripts/same_outputs.py --ref-bin OLD/crawler [--new-bin target/release/crawler]
    scripts/same_outputs.py --ref-commit COMMIT      # builds COMMIT in a git worktree first

`--new-scheme jacobi` gives the new build copies of the topologies with that `[time] scheme`
(the reference keeps the files as they are): a reference older than the overlap default
ran the Jacobi scheme for every bundled topology.

Exit status 0 when everything matches, 1 otherwise (each difference is printed).
"""

import argparse
import json
import pathlib
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parent.parent
METHODS = {
    "coupled": ["simulate", "--method", "coupled"],
    "lockstep": ["simulate", "--method", "lockstep"],
    "run": ["run", "--quiet"],
}
# Keys whose values change from one run of the same build to the next.
VOLATILE = {
    ("stats", "wall_seconds"),
    ("distributed", "run_id"),
    ("distributed", "pids"),
    ("distributed", "stepping_seconds"),
    ("distributed", "neighbour_latency"),
    ("distributed", "stale_runs_removed"),
}


def build_ref(commit: str, work: pathlib.Path) -> pathlib.Path:
    tree = work / "ref-tree"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), commit],
                   check=True)
    subprocess.run(["cargo", "build", "--release", "--bin", "crawler"], cwd=tree, check=True)
    return tree / "target" / "release" / "crawler"


def run(binary: pathlib.Path, args: list, out: pathlib.Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(binary), *args, "--out", str(out)], cwd=ROOT,
                          capture_output=True, text=True)


def with_scheme(topo: pathlib.Path, scheme: str, work: pathlib.Path) -> pathlib.Path:
    """A copy of `topo` whose [time] table (added if missing) names `scheme`."""
    text = topo.read_text()
    line = f'scheme = "{scheme}"'
    text = text.replace("[time]", f"[time]\n{line}", 1) if "[time]" in text else \
        text + f"\n[time]\n{line}\n"
    copy = work / "schemed" / topo.name
    copy.parent.mkdir(parents=True, exist_ok=True)
    copy.write_text(text)
    return copy


def compare_json(old, new, path, diffs, added):
    if tuple(path) in VOLATILE:
        return
    if isinstance(old, dict) and isinstance(new, dict):
        for k in old:
            if k not in new:
                diffs.append(f"{'.'.join(path + [k])}: dropped")
            else:
                compare_json(old[k], new[k], path + [k], diffs, added)
        for k in new:
            if k not in old:
                added.add(".".join(path + [k]))
    elif old != new:
        diffs.append(f"{'.'.join(path)}: {json.dumps(old)[:120]} != {json.dumps(new)[:120]}")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--ref-bin", type=pathlib.Path)
    p.add_argument("--ref-commit")
    p.add_argument("--new-bin", type=pathlib.Path, default=ROOT / "target/release/crawler")
    p.add_argument("--topology", action="append", help="only these files (repeatable)")
    p.add_argument("--new-scheme", help="the new build's [time] scheme (copies of the files)")
    a = p.parse_args()
    work = pathlib.Path(tempfile.mkdtemp(prefix="same-outputs-"))
    if a.ref_bin is None:
        if a.ref_commit is None:
            p.error("give --ref-bin or --ref-commit")
        a.ref_bin = build_ref(a.ref_commit, work)
    files = a.topology or sorted(str(f.relative_to(ROOT)) for f in (ROOT / "topologies").glob("*.toml"))
    failures = 0
    added = set()
    for topo in files:
        for method, args in METHODS.items():
            outs = {}
            for label, binary in (("ref", a.ref_bin), ("new", a.new_bin)):
                out = work / label / pathlib.Path(topo).stem / method
                given = topo
                if label == "new" and a.new_scheme:
                    given = str(with_scheme(ROOT / topo, a.new_scheme, work))
                r = run(binary, [*args[:1], given, *args[1:]], out)
                outs[label] = (out, r)
            diffs = []
            (ro, rr), (no, nr) = outs["ref"], outs["new"]
            if rr.returncode != nr.returncode:
                diffs.append(f"exit {rr.returncode} != {nr.returncode}: {nr.stderr.strip()[:300]}")
            for name in ("trajectory.csv", "events.csv"):
                a_bytes, b_bytes = (ro / name).read_bytes(), (no / name).read_bytes()
                if a_bytes != b_bytes:
                    diffs.append(f"{name} differs ({len(a_bytes)} vs {len(b_bytes)} bytes)")
            old = json.loads((ro / "summary.json").read_text())
            new = json.loads((no / "summary.json").read_text())
            if a.new_scheme:
                new["source"] = old.get("source")  # the copy's path
            compare_json(old, new, [], diffs, added)
            rows = (no / "trajectory.csv").read_text().count("\n") - 1
            status = "same" if not diffs else "DIFFERENT"
            print(f"{topo:36} {method:9} {status:9} ({rows} trajectory rows)")
            for d in diffs:
                print(f"    {d}")
            failures += bool(diffs)
    if added:
        print("keys only in the new build:", ", ".join(sorted(added)))
    print(f"{failures} of {len(files) * len(METHODS)} cases differ")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
