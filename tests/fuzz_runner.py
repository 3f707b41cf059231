"""Load mutants (:mod:`file_mutants`) in a child process under a memory limit, and judge
each outcome: the runner of tests/test_file_fuzz.py and benches/file_fuzz.py.

One child loads a whole batch, so the cost of importing vcs (and torch) is paid once. It
limits its own address space (``RLIMIT_AS``) to its size after the imports plus
``limit_mb``, so a loader that allocates what a file declares fails there instead of on the
machine. Before each mutant it writes ``start`` to a results file and to its stderr, after it
``done`` with the outcome, flushed: when it dies (a crash, the kernel) or stops answering (a
hang), the parent knows which mutant did it, records it, and starts a new child from the
next one. Whatever the child prints between a mutant's two marks (a library's warning line)
is that mutant's too.

Outcomes: ``refused`` (a FileFormatError naming the path, or FileNotFoundError where the
path is missing), ``equal`` (loaded, every array and field the same as the original's, and
saved again the same) and the escapes: ``escaped`` (any other exception, or an error that
does not name the file), ``changed`` (loaded with other content, or saved again with
other), ``warned`` (a Python warning), ``printed`` (a line on stderr), ``crashed``,
``hung``, ``engine`` (the mutant could not be built: a bug here, not in vcs).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter, defaultdict
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import file_mutants as fm

ESCAPES = ("escaped", "changed", "warned", "printed", "crashed", "hung", "engine")


@dataclass(frozen=True)
class Result:
    """What became of one mutant."""

    index: int
    format: str
    family: str
    label: str
    outcome: str
    detail: str
    #: Peak resident memory while loading, above what the child held before.
    peak_mb: float
    seconds: float

    @property
    def escaped(self) -> bool:
        return self.outcome in ESCAPES


#: Seconds a new child may take to start before it counts as stalled.
_STARTUP_S = 120.0


def label(recipe: fm.Recipe) -> str:
    """A short description of a mutant, for tables and failure messages."""
    skip = {"format", "index", "op"}
    parts = [f"{k}={v}" for k, v in recipe.items() if k not in skip and k != "bytes"]
    if "bytes" in recipe:
        parts.append(f"bytes={recipe['bytes']}")
    return f"{recipe['op']} " + " ".join(parts)


# -- the child -------------------------------------------------------------------------------


def _load(fmt: str, path: Path) -> Any:
    if fmt == "irep":
        from vcs.irep.representation import IRepresentation

        return IRepresentation.load(path)
    if fmt == "sightings":
        from vcs.io.sightings import Sightings

        return Sightings.load(path)
    from vcs.io.store import SightingStore

    return SightingStore.open(path)


def _content(fmt: str, obj: Any) -> dict[str, Any]:
    """Everything a loaded object holds, as plain values and array bytes."""

    def arr(a: Any) -> tuple[str, tuple[int, ...], bytes]:
        import numpy as np

        a = np.ascontiguousarray(a)
        return (a.dtype.str, a.shape, a.tobytes())

    if fmt == "irep":
        header, arrays = obj._members()
        return {
            "header": json.dumps(header, sort_keys=True),
            **{k: arr(v) for k, v in arrays.items()},
        }
    if fmt == "sightings":
        return {
            "images": arr(obj.images),
            "q": arr(obj.q),
            "names": (obj.camera_names, obj.joint_names),
        }
    try:
        s = obj.to_sightings()
        return {
            "fields": (
                len(obj),
                obj.complete,
                obj.image_shape,
                obj.n_dof,
                obj.joint_names,
                obj.camera_names,
                json.dumps(obj.sampling, sort_keys=True),
            ),
            "images": arr(s.images),
            "q": arr(s.q),
            "masks": arr(obj.silhouettes()) if obj.masks is not None else None,
        }
    finally:
        obj.close()


def _limit_memory(limit_mb: int) -> None:
    import resource

    with open("/proc/self/statm") as fh:
        size = int(fh.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    _, hard = resource.getrlimit(resource.RLIMIT_AS)
    resource.setrlimit(resource.RLIMIT_AS, (size + (limit_mb << 20), hard))


def _reset_peak() -> None:
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")  # resets VmHWM, the peak resident size
    except OSError:
        pass


def _peak_mb() -> float:
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _judge(fmt: str, recipe: fm.Recipe, path: Path, reference: dict[str, Any]) -> tuple[str, str]:
    import warnings

    from vcs.errors import FileFormatError

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            loaded = _load(fmt, path)
            got = _content(fmt, loaded)
            outcome, detail = ("equal", "") if got == reference else ("changed", "")
            if outcome == "equal" and fmt != "store":
                # What loads must save again as it was (a number no float holds once loaded
                # and failed only there).
                again = path.with_name("resaved" + path.suffix)
                loaded.save(again)
                if _content(fmt, _load(fmt, again)) != reference:
                    outcome, detail = "changed", "saved again with other content"
        except FileFormatError as exc:
            named = str(path) in str(exc)
            outcome, detail = ("refused" if named else "escaped"), str(exc)[:300]
            if not named:
                detail = "does not name the file: " + detail
        except FileNotFoundError as exc:
            outcome = "refused" if fm.may_be_missing(recipe) else "escaped"
            detail = f"FileNotFoundError: {exc}"[:300]
        except BaseException as exc:  # noqa: BLE001 - judging every escape is the point
            if isinstance(exc, KeyboardInterrupt):
                raise
            outcome, detail = "escaped", f"{type(exc).__name__}: {exc}"[:300]
    if caught and outcome in ("refused", "equal"):
        outcome = "warned"
        detail = "; ".join(f"{w.category.__name__}: {w.message}" for w in caught)[:300]
    return outcome, detail


def child_main(jobs_file: str, results_file: str, start: int, limit_mb: int) -> None:
    jobs = json.loads(Path(jobs_file).read_text())
    originals = {k: Path(v) for k, v in jobs["originals"].items()}
    recipes = jobs["recipes"]
    references = {fmt: _content(fmt, _load(fmt, p)) for fmt, p in originals.items()}
    _limit_memory(limit_mb)
    scratch = Path(jobs["scratch"])
    with open(results_file, "a") as out:

        def say(record: dict[str, Any]) -> None:
            out.write(json.dumps(record) + "\n")
            out.flush()

        say({"ready": start})
        for i in range(start, len(recipes)):
            recipe = recipes[i]
            fmt = recipe["format"]
            say({"start": i})
            print(f"@@start {i}", file=sys.stderr, flush=True)
            work = Path(tempfile.mkdtemp(dir=scratch))
            t0 = time.perf_counter()
            peak = 0.0
            try:
                try:
                    path = fm.materialise(recipe, originals[fmt], work)
                except Exception as exc:  # noqa: BLE001
                    outcome, detail = "engine", f"{type(exc).__name__}: {exc}"[:300]
                else:
                    _reset_peak()
                    before = _peak_mb()
                    outcome, detail = _judge(fmt, recipe, path, references[fmt])
                peak = _peak_mb() - before
            finally:
                shutil.rmtree(work, ignore_errors=True)
            print(f"@@done {i}", file=sys.stderr, flush=True)
            say(
                {
                    "done": i,
                    "outcome": outcome,
                    "detail": detail,
                    "peak_mb": peak,
                    "seconds": time.perf_counter() - t0,
                }
            )


# -- the parent ------------------------------------------------------------------------------


def _child_env() -> dict[str, str]:
    import vcs

    here = Path(__file__).resolve().parent
    package_root = Path(vcs.__file__).resolve().parent.parent
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(package_root), str(here)])
    # One thread each: thread stacks count against the address-space limit, and the
    # machine is shared.
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "RAYON_NUM_THREADS"):
        env[var] = "1"
    return env


def _printed(stderr: str) -> dict[int, str]:
    """What the child printed between each mutant's marks."""
    out: dict[int, str] = {}
    current = None
    lines: list[str] = []
    for line in stderr.splitlines():
        if line.startswith("@@start "):
            current, lines = int(line.split()[1]), []
        elif line.startswith("@@done ") and current is not None:
            if any(s.strip() for s in lines):
                out[current] = " | ".join(s.strip() for s in lines if s.strip())[:300]
            current = None
        elif current is not None:
            lines.append(line)
    return out


def run_mutants(
    originals: dict[str, Path],
    recipes: list[fm.Recipe],
    *,
    limit_mb: int = 1024,
    timeout_s: float = 60.0,
    scratch: Path | None = None,
) -> list[Result]:
    """Load every mutant in a child process (restarted after a crash or a hang) and judge it."""
    own = scratch is None
    scratch = Path(tempfile.mkdtemp(prefix="vcs-fuzz-")) if scratch is None else scratch
    jobs = scratch / "jobs.json"
    jobs.write_text(
        json.dumps(
            {
                "originals": {k: str(v) for k, v in originals.items()},
                "recipes": recipes,
                "scratch": str(scratch),
            }
        )
    )
    done: dict[int, dict[str, Any]] = {}
    start = 0
    try:
        while start < len(recipes):
            start = _one_child(jobs, scratch, start, len(recipes), limit_mb, timeout_s, done)
    finally:
        if own:
            shutil.rmtree(scratch, ignore_errors=True)
    results = []
    for i, recipe in enumerate(recipes):
        r = done[i]
        results.append(
            Result(
                i,
                recipe["format"],
                fm.family(recipe),
                label(recipe),
                r["outcome"],
                r["detail"],
                r.get("peak_mb", 0.0),
                r.get("seconds", 0.0),
            )
        )
    return results


def _one_child(
    jobs: Path,
    scratch: Path,
    start: int,
    n: int,
    limit_mb: int,
    timeout_s: float,
    done: dict[int, dict[str, Any]],
) -> int:
    """Run a child from ``start``; returns where the next one starts."""
    results = scratch / f"results-{start}.jsonl"
    errors = scratch / f"stderr-{start}.txt"
    with open(errors, "w") as err:
        proc = subprocess.Popen(
            [
                sys.executable,
                __file__,
                "--child",
                str(jobs),
                str(results),
                str(start),
                str(limit_mb),
            ],
            env=_child_env(),
            stdout=subprocess.DEVNULL,
            stderr=err,
        )
    last, current, ready = time.monotonic(), None, False
    seen = 0
    try:
        while True:
            exited = proc.poll() is not None
            lines = results.read_text().splitlines() if results.exists() else []
            for line in lines[seen:]:
                record = json.loads(line)
                last = time.monotonic()
                if "ready" in record:
                    ready = True
                elif "start" in record:
                    current = record["start"]
                elif "done" in record:
                    done[record["done"]] = record
                    current = None
            seen = len(lines)
            if exited:
                break
            # A child still starting (importing numpy, torch-free vcs) is not a stalled
            # mutant: on a loaded machine its start alone has taken more than 3 s.
            limit = timeout_s if ready else max(timeout_s, _STARTUP_S)
            if time.monotonic() - last > limit:
                proc.kill()
                proc.wait()
                if current is None:
                    raise RuntimeError(
                        f"fuzz child stalled outside a mutant:\n{errors.read_text()}"
                    )
                done[current] = {"outcome": "hung", "detail": f"no answer in {timeout_s:.0f} s"}
                return current + 1
            time.sleep(0.02)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    printed = _printed(errors.read_text())
    for i, text in printed.items():
        if i in done and done[i]["outcome"] not in ESCAPES:
            done[i] = {**done[i], "outcome": "printed", "detail": text}
    if current is not None:
        done[current] = {"outcome": "crashed", "detail": f"child exit status {proc.returncode}"}
        return current + 1
    if not ready or (proc.returncode != 0 and len(done) < n):
        raise RuntimeError(
            f"fuzz child failed (status {proc.returncode}):\n{errors.read_text()[-3000:]}"
        )
    return n


# -- the table -------------------------------------------------------------------------------


def table(results: Iterable[Result]) -> str:
    """Per format: tried, refused, loaded equal, escaped (with the escapes by kind)."""
    by_format: dict[str, list[Result]] = defaultdict(list)
    for r in results:
        by_format[r.format].append(r)
    rows = ["| format | tried | refused | loaded equal | escaped |", "|---|---:|---:|---:|---:|"]
    for fmt in fm.FORMATS:
        rs = by_format.get(fmt, [])
        if not rs:
            continue
        kinds = Counter(r.outcome for r in rs)
        esc = sum(kinds[k] for k in ESCAPES)
        detail = ", ".join(f"{kinds[k]} {k}" for k in ESCAPES if kinds[k])
        rows.append(
            f"| {fmt} | {len(rs)} | {kinds['refused']} | {kinds['equal']} | "
            f"{esc}{f' ({detail})' if detail else ''} |"
        )
    return "\n".join(rows)


def family_table(results: Iterable[Result]) -> str:
    """Per format and family of mutation: tried, refused, loaded equal, escaped."""
    counts: dict[tuple[str, str], Counter[str]] = defaultdict(Counter)
    for r in results:
        counts[(r.format, r.family)]["tried"] += 1
        counts[(r.format, r.family)]["escaped" if r.escaped else r.outcome] += 1
    rows = [
        "| format | family | tried | refused | loaded equal | escaped |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for (fmt, fam), c in sorted(
        counts.items(), key=lambda kv: (fm.FORMATS.index(kv[0][0]), kv[0][1])
    ):
        rows.append(
            f"| {fmt} | {fam} | {c['tried']} | {c['refused']} | {c['equal']} | {c['escaped']} |"
        )
    return "\n".join(rows)


if __name__ == "__main__":
    if len(sys.argv) == 6 and sys.argv[1] == "--child":
        child_main(sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5]))
    else:
        raise SystemExit("usage: fuzz_runner.py --child JOBS RESULTS START LIMIT_MB (internal)")
