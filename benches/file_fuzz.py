"""Files from strangers, at length: the fuzz of tests/test_file_fuzz.py with many more mutants,
the bombs with their peak memory, and saves killed at random moments (issue 20).

    PYTHONPATH=python:tests python benches/file_fuzz.py [--mutants 2000] [--seed 1]
        [--limit-mb 1024] [--kill-rounds 50] [--numbers one|all]

Per format (i-representation, sightings, sighting store), ``--mutants`` mutants
(:mod:`file_mutants`: truncations, byte flips, zip-level and ``.npy``-header edits, member
rewrites, bombs, folders and FIFOs in place of files, numbers no float or 64 bits hold at
every number of the JSON headers: one drawn at each, or ``--numbers all`` of them) are
loaded in a child process whose address space is limited to ``--limit-mb`` above what it
holds after its imports
(:mod:`fuzz_runner`). Prints the table per format (tried / refused / loaded equal /
escaped), the same per family of mutation, every bomb with the peak memory its load took
above the child's baseline, and the kill-during-save rounds of each writer (:mod:`kill_saves`:
sightings, an i-representation, via-points); writes
``bench-results/file_fuzz.json``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

import file_mutants as fm
import fuzz_runner as fr
from kill_saves import WRITERS, kill_rounds


def _writer_folder(root: Path, writer: str, irep_file: Path) -> Path:
    """The folder a writer's kill rounds save in; an i-representation's two versions are
    the original and the same with other map weights."""
    folder = root / writer
    folder.mkdir(parents=True, exist_ok=True)
    if writer == "irep":
        from vcs.irep.representation import IRepresentation

        irep = IRepresentation.load(irep_file)
        irep.save(folder / "version-0.vcs")
        weight, bias = irep.forward_map.layers_[0]
        irep.forward_map.layers_[0] = (weight + 1.0, bias)
        irep.save(folder / "version-1.vcs")
    return folder


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--mutants", type=int, default=2000, help="mutants per format")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--limit-mb", type=int, default=1024)
    parser.add_argument("--kill-rounds", type=int, default=50)
    parser.add_argument("--numbers", choices=["one", "all"], default="one")
    parser.add_argument("--out", default="bench-results")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix="vcs-file-fuzz-") as tmp:
        work = Path(tmp)
        t0 = time.perf_counter()
        originals = fm.make_originals(work / "originals")
        recipes = []
        for fmt in fm.FORMATS:
            recipes += fm.plan(fmt, originals[fmt], args.mutants, args.seed, args.numbers)
        recipes = [{**r, "index": i} for i, r in enumerate(recipes)]
        t1 = time.perf_counter()
        results = fr.run_mutants(originals, recipes, limit_mb=args.limit_mb, scratch=work)
        t2 = time.perf_counter()
        kills = {
            writer: kill_rounds(
                _writer_folder(work / "kills", writer, originals["irep"]),
                args.kill_rounds,
                seed=args.seed,
                writer=writer,
            )
            for writer in WRITERS
        }
        t3 = time.perf_counter()

    print(
        f"## Fuzz: {len(recipes)} mutants (seed {args.seed}), child limited to "
        f"{args.limit_mb} MiB above its baseline; {t2 - t1:.0f} s\n"
    )
    print(fr.table(results))
    print()
    print(fr.family_table(results))
    print("\n## Bombs (peak memory of the load above the child's baseline)\n")
    print("| format | bomb | outcome | peak MB | seconds | message |")
    print("|---|---|---|---:|---:|---|")
    for r in results:
        if r.family == "bomb":
            msg = r.detail.split(": ", 1)[-1][:110]
            print(
                f"| {r.format} | {r.label.split('=', 1)[-1]} | {r.outcome} | {r.peak_mb:.1f} | "
                f"{r.seconds:.2f} | {msg} |"
            )
    escapes = [r for r in results if r.escaped]
    if escapes:
        print("\n## Escapes\n")
        for r in escapes:
            print(f"- {r.format} {r.outcome}: {r.label[:160]}: {r.detail}")
    print(f"\n## Kill during save ({t3 - t2:.0f} s)\n")
    for writer, report in kills.items():
        print(f"- {writer}: {report.line()}")
    print(f"\n(originals made in {t1 - t0:.0f} s)")

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "file_fuzz.json").write_text(
        json.dumps(
            {
                "mutants_per_format": args.mutants,
                "seed": args.seed,
                "limit_mb": args.limit_mb,
                "results": [asdict(r) for r in results],
                "kills": {writer: asdict(report) for writer, report in kills.items()},
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
