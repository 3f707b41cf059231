"""The ``vcs`` command line (also ``python -m vcs``).

    vcs demo [disk|arm2|arm3|trajectory|scara|carrier|panda|xarm|all] [--out vcs-report]
    vcs discover --images DIR|VIDEO --q FILE.csv --out irep.vcs
    vcs discover --bag PATH --image-topic TOPIC --joint-topic TOPIC [--joints a,b,c]
                 [--max-lag SECONDS] --out irep.vcs
    vcs plan irep.vcs --obstacle IMG [--obstacle IMG ...]
             --start IMG [--start-q-joint NAME=Q ...]|--start-q ...
             --goal IMG [--goal-q-joint NAME=Q ...]|--goal-q ... [--csv FILE] [--report DIR]
    vcs plan irep.vcs --obstacle IMG [...] --pairs FILE.csv --out DIR [--report DIR]
    vcs dof [--robot arm2]

``demo`` runs the whole paper on a built-in simulated robot (``panda`` and ``xarm``: URDF arms
in pybullet, the ``urdf`` extra) and writes a report folder with an ``index.html``;
``discover`` turns your own robot's pictures and commands (or a ROS bag of them) into an
i-representation file; ``plan`` plans on one, around obstacles given as pictures, and prints
the joint via-points as CSV (and on stderr the clearance the route keeps, in pixels).
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO, Literal, NoReturn, get_args

import numpy as np

from vcs.errors import (
    DofWarning,
    ObstaclePictureWarning,
    PlanningError,
    SightingsWarning,
    VcsError,
)
from vcs.irep.settings import Axes, Disconnected, DiscoverSettings, NeighbourhoodSource
from vcs.space.graph import Geodesics

if TYPE_CHECKING:
    from vcs.app.report.plan_ends import PlanEnd
    from vcs.io.sightings import Sightings

__all__ = ["main", "build_parser", "EXIT_BAD_INPUT", "EXIT_NO_PATH"]

#: Exit status for missing files, unreadable or ill-shaped input (argparse also uses 2).
EXIT_BAD_INPUT = 2
#: Exit status when the planner finds no path (or start/goal is blocked).
EXIT_NO_PATH = 3

_TABLE_DIMS = 6
#: A --pairs CSV of more is not a list of pairs to plan one by one (a million rows of two
#: picture names is about 40 MB).
_MAX_PAIRS_BYTES = 64 << 20


# -- outputs, checked before the work --------------------------------------------------------


def _output_file(path: str | None, option: str) -> None:
    """Refuse, before any work, a file the command could not write at its end: a run of
    minutes should not fail on a typo in its destination, nor replace a FIFO or a link."""
    import os

    from vcs.errors import InputError
    from vcs.io.atomic import check_destination

    if path is None:
        return
    try:
        folder = check_destination(path).parent
    except IsADirectoryError:
        raise InputError(f"{option} {path}: is a folder; give a file name") from None
    except FileNotFoundError:
        where = Path(path).parent
        raise InputError(f"{option} {path}: the folder {where} does not exist") from None
    except InputError as exc:
        raise InputError(f"{option} {exc}") from None
    if not os.access(folder, os.W_OK):
        raise InputError(f"{option} {path}: the folder {folder} is not writable")


def _int_from(text: str, low: int, high: int | None = None) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text[:40]!r} is not an integer") from None
    if value < low or (high is not None and value > high):
        shown = str(value) if len(str(value)) <= 24 else f"an integer of {len(str(value))} digits"
        bound = f"at least {low}" if high is None else f"from {low} to {high}"
        raise argparse.ArgumentTypeError(f"{shown} is not {bound}")
    return value


def _positive_int(text: str) -> int:
    """An argparse type: an integer of at least 1."""
    return _int_from(text, 1)


def _pixels(text: str) -> int:
    """An argparse type: a whole number of pixels, 0 or more (the roadmap bounds it by the
    pictures' size)."""
    return _int_from(text, 0)


def _seed(text: str) -> int:
    """An argparse type: a random seed numpy, torch and the kernels all take."""
    return _int_from(text, 0, 2**63 - 1)


class _Parser(argparse.ArgumentParser):
    """argparse, its errors in the one line every other vcs error takes (the usage block it
    prints is what ``--help`` is for)."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_BAD_INPUT, f"vcs: error: {message} (see {self.prog} --help)\n")


def _output_folder(path: str | None, option: str) -> None:
    """Make an output folder before the work, so that a file in its place or a folder
    that cannot be made is reported at once."""
    from vcs.errors import InputError

    if path is None:
        return
    try:
        Path(path).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{option} {path}: cannot be made a folder ({exc.strerror})") from None


# -- vcs demo --------------------------------------------------------------------------------


def _demo(args: argparse.Namespace) -> int:
    from vcs.app.demo import DEMO_SETTINGS, run_demo
    from vcs.app.demo_all import default_jobs, run_demos
    from vcs.app.report import write_summary
    from vcs.app.report.story import Section, Table, write_story

    names = list(DEMO_SETTINGS) if args.robot == "all" else [args.robot]
    _output_folder(args.out, "--out")
    out = Path(args.out)
    t0 = time.perf_counter()
    if len(names) == 1:
        # One case study: its errors are the command's.
        run_demo(names[0], out, n_sightings=args.n, seed=args.seed, progress=not args.quiet)
        return 0
    jobs = default_jobs(len(names)) if args.jobs is None else args.jobs
    results = run_demos(
        names, out, jobs=jobs, n_sightings=args.n, seed=args.seed, progress=not args.quiet
    )
    summaries = [r.summary for r in results if r.summary is not None]
    failed = [r.name for r in results if r.failed is not None]
    header = ["robot", "true DOF", "estimated DOF"]
    header += [f"RV d={d}" for d in range(1, _TABLE_DIMS + 1)]
    header += ["planned", "refused: truth agrees", "cameras cannot tell", "planner's own"]
    header += ["collision-free", "fig. 6 ratio", "seconds"]
    rows = [_table_row(s) for s in summaries]
    if rows:
        print(_format_table(header, rows))
    seconds = round(time.perf_counter() - t0, 1)
    write_summary(out, {"cases": summaries, "seconds": seconds, "jobs": jobs})
    write_story(
        out,
        title="vcs demo: the paper's case studies",
        lead=[
            f"{len(summaries)} case studies run end to end in "
            f"{seconds:.0f} s, {jobs} at a time (the seconds of each are "
            "its own, on a shared machine). Each robot's own report, one section per "
            "stage, is linked in its section below."
        ],
        sections=[_case_section(out, s) for s in summaries]
        + [
            Section(
                "table",
                "All case studies",
                ["The numbers of every case, as the command line printed them."],
                tables=[Table("Case studies", header, rows)],
            )
        ],
        files=[("every number of every case, for programs", out / "summary.json")],
    )
    print(f"report: {out / 'index.html'}")
    if failed:
        print(f"vcs: error: demo failed for {', '.join(failed)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return 0


def _case_section(out: Path, s: dict):  # type: ignore[no-untyped-def]
    """One case study of ``vcs demo all``: its result in a sentence, its roadmap, and a link
    to its whole report."""
    from vcs.app.report.story import Figure, Section

    t = s["trials"]
    folder = out / s["robot"]
    figures = [
        Figure(folder / file, caption)
        for file, caption in (
            ("vcs.png", "The Visual Roadmap in the VCS (with the route, when one was planned)."),
            ("index.html", f"The whole report of {s['robot']}, one section per stage."),
        )
        if (folder / file).is_file()
    ]
    return Section(
        s["robot"],
        f"{s['robot']}: {s.get('paper') or 'a case study'}",
        [
            f"DOF {s['estimated_dof']} estimated from the pictures (true {s['true_dof']}); "
            f"{t['found']} of {t['pairs']} random start/goal pairs planned, "
            f"{100 * t['collision_free_share']:.0f}% of them collision-free; figure 6: "
            f"{s['figure6']['ratio']:.1f} times lower error from the VCS; "
            f"{s['seconds_total']:.0f} s."
        ],
        figures,
    )


def _table_row(s: dict) -> list[str]:
    rv = list(np.asarray(s["residual_variance"], dtype=float))[:_TABLE_DIMS]
    rv += [float("nan")] * (_TABLE_DIMS - len(rv))
    t = s["trials"]
    judged = t.get("failures_by_truth", {})

    def refused(*verdicts: str) -> str:
        return str(sum(sum(judged.get(v, {}).values()) for v in verdicts))

    return [
        s["robot"],
        str(s["true_dof"]),
        str(s["estimated_dof"]),
        *(f"{v:.3g}" for v in rv),
        f"{t['found']}/{t['pairs']}",
        refused("truly blocked", "truly disconnected"),
        refused("cameras cannot tell"),
        refused("planner: truth connects"),
        f"{100 * t['collision_free_share']:.0f}%",
        f"{s['figure6']['ratio']:.1f}",
        f"{s['seconds_total']:.0f}",
    ]


def _format_table(header: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(header)]
    lines = ["  ".join(h.rjust(w) for h, w in zip(header, widths, strict=True))]
    lines += ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    return "\n".join(lines)


# -- vcs discover ----------------------------------------------------------------------------


def _periods_option(text: str) -> str | dict[str, float] | None:
    """``--periods``: ``auto``, ``none``, or ``NAME=PERIOD`` pairs separated by commas."""
    from vcs.errors import InputError

    if text in ("auto", "none"):
        return None if text == "none" else "auto"
    periods = {}
    for item in text.split(","):
        name, sep, value = item.partition("=")
        try:
            periods[name.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep or not name.strip():
            raise InputError(f"--periods takes auto, none or NAME=PERIOD,..., got {text!r}")
    return periods


def _discover(args: argparse.Namespace) -> int:
    from vcs.app.plots import scree_plot
    from vcs.errors import InputError
    from vcs.irep.discovery import discover
    from vcs.world import Sightings

    _output_file(args.out, "--out")  # before any work: a bad path fails at once
    if args.bag is not None:
        source, sightings = _bag_sightings(args)
    else:
        for dest, flag in _BAG_OPTIONS.items():
            if getattr(args, dest) is not None:
                raise InputError(f"{flag} goes with --bag")
        if args.images is None or args.q is None:
            raise InputError(
                "give the sightings as --images DIR|VIDEO with --q FILE.csv, "
                "or as --bag PATH with --image-topic and --joint-topic"
            )
        source = Path(args.images)
        if not source.exists():
            raise InputError(f"{source} does not exist")
        if not Path(args.q).is_file():
            raise InputError(f"{args.q} is not a file")
        if source.is_dir():
            sightings = Sightings.from_folder(source, args.q)
        else:
            sightings = Sightings.from_video(source, args.q)
    sightings, still = sightings.moving_joints()
    if still:
        print(
            f"vcs: left out {len(still)} joint(s) that never move in the commands: "
            f"{', '.join(still)}; the i-representation holds "
            f"{', '.join(sightings.joint_names or ())}",
            file=sys.stderr,
        )
    settings = DiscoverSettings(
        n_neighbors=args.n_neighbors,
        dof=args.dof,
        geodesics=args.geodesics,
        neighbourhoods=args.neighbourhoods,
        axes=args.axes,
        disconnected=args.disconnected,
        smoothing=args.smoothing,
        picture_epochs=args.picture_epochs,
        random_state=args.seed,
    )
    irep = discover(
        sightings.images,
        sightings.q,
        settings,
        progress=not args.quiet,
        joint_names=sightings.joint_names,
        periods=_periods_option(args.periods),
    )
    out = irep.save(args.out)
    print(f"{len(sightings)} sightings from {source}: DOF {irep.dof} ({irep.dof_evidence})")
    if irep.periods.any:
        print(irep.periods.describe(irep.joint_names))
    assert irep.fidelity is not None  # discover measures it
    print(irep.fidelity.summary())
    if args.dof is None:
        scree = scree_plot(
            irep.residual_variance,
            irep.dof,
            out.with_name(out.stem + "-scree.png"),
            title=f"{source.name}: residual variance",
        )
        print(f"i-representation: {out}; scree plot: {scree}")
    else:
        print(f"i-representation: {out} (DOF given, so no residual-variance curve to plot)")
    return 0


#: The options that go with --bag, by their names among the parsed arguments.
_BAG_OPTIONS = {
    "image_topic": "--image-topic",
    "joint_topic": "--joint-topic",
    "joints": "--joints",
    "max_lag": "--max-lag",
}


def _bag_sightings(args: argparse.Namespace) -> tuple[Path, Sightings]:
    """The sightings of ``--bag``, its frames paired with joint states; prints the counts."""
    from vcs.errors import InputError
    from vcs.io import read_bag

    if args.images is not None or args.q is not None:
        raise InputError("--bag replaces --images and --q; give one or the other")
    missing = [_BAG_OPTIONS[d] for d in ("image_topic", "joint_topic") if getattr(args, d) is None]
    if missing:
        raise InputError(f"--bag needs {' and '.join(missing)}")
    joints = None
    if args.joints is not None:
        joints = [j.strip() for j in args.joints.split(",") if j.strip()]
        if not joints:
            raise InputError("--joints needs joint names, comma-separated")
    source = Path(args.bag)
    sightings, report = read_bag(
        source,
        args.image_topic,
        args.joint_topic,
        joints=joints,
        max_lag=args.max_lag,
        progress=not args.quiet,
    )
    print(f"{source}: {report.summary()}")
    return source, sightings


# -- vcs plan --------------------------------------------------------------------------------


def _read_image(path: str) -> np.ndarray:
    from vcs.io.images import read_image

    return read_image(path)


def _obstacle_pictures(spec: str) -> np.ndarray:
    """The pictures of one --obstacle (comma-separated), one size for all."""
    from vcs.errors import InputError

    paths = spec.split(",")
    pictures = [_read_image(p) for p in paths]
    sizes = {p.shape for p in pictures}
    if len(sizes) > 1:
        listed = ", ".join(
            f"{path} {pic.shape[1]}x{pic.shape[0]}"
            for path, pic in zip(paths, pictures, strict=True)
        )
        raise InputError(f"--obstacle pictures of one obstacle must be of one size: {listed}")
    return np.stack(pictures) if len(pictures) > 1 else pictures[0]


def _end(
    image: str | None,
    q: list[float] | None,
    side: Literal["start", "goal"],
    joints: list[str] | None = None,
) -> PlanEnd:
    from vcs.app.report.plan_ends import PlanEnd
    from vcs.errors import InputError

    if (image is None) == (q is None):
        raise InputError(f"give the {side} either as --{side} IMAGE or as --{side}-q VALUES")
    given = _joint_values(joints or [], f"--{side}-q-joint")
    if image is not None:
        return PlanEnd(side, _read_image(image), image, given)
    if given:
        raise InputError(f"--{side}-q-joint goes with --{side} IMAGE: --{side}-q gives every joint")
    return PlanEnd(side, np.asarray(q, dtype=np.float64))


def _joint_values(items: list[str], flag: str) -> dict[str, float]:
    """``NAME=VALUE`` items of a repeated option, as a mapping."""
    from vcs.errors import InputError

    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.rpartition("=")
        try:
            number = float(value)
        except ValueError:
            sep = ""
        if not sep or not name or not np.isfinite(number):
            raise InputError(f"{flag} takes NAME=VALUE with a finite number, got {item!r}")
        if name in out:
            raise InputError(f"{flag} gives {name!r} twice")
        out[name] = number
    return out


def _plan(args: argparse.Namespace) -> int:
    from vcs.app.report.words import clearance_words
    from vcs.errors import InputError
    from vcs.io.via_points import via_points_csv, write_via_points
    from vcs.irep.representation import IRepresentation
    from vcs.plan.pictures import PictureRoadmap

    if not args.obstacle:
        raise InputError("give at least one --obstacle picture")
    if args.pairs is not None and args.out is None:
        raise InputError("--pairs needs --out, the folder for each pair's via-points")
    _output_file(args.csv, "--csv")
    _output_folder(args.report, "--report")
    _output_folder(args.out if args.pairs is not None else None, "--out")
    irep = IRepresentation.load(args.irep)
    # No robot to move from the command line: the local planner checks poses against the
    # nearest sightings' silhouettes (PictureRoadmap.offline).
    roadmap = PictureRoadmap.offline(irep, interpolate=args.interpolate, margin=args.margin)
    for spec in args.obstacle:
        roadmap.add_obstacle_picture(_obstacle_pictures(spec))
    if args.pairs is not None:
        return _plan_pairs(args, irep, roadmap)
    ends = (
        _end(args.start, args.start_q, "start", args.start_q_joint),
        _end(args.goal, args.goal_q, "goal", args.goal_q_joint),
    )
    try:
        path = roadmap.plan(
            ends[0].value,
            ends[1].value,
            mode=args.mode,
            start_q=ends[0].given or None,
            goal_q=ends[1].given or None,
        )
    except PlanningError as exc:
        if args.report:
            from vcs.app.report.plan_runs import write_plan_report

            # A refused plan is worth a page too: the scene and the roadmap say why.
            page = write_plan_report(
                args.report, roadmap, None, source=str(args.irep), ends=ends, failure=exc
            )
            print(f"report: {page}", file=sys.stderr)
        raise  # main() says why in a line and exits with EXIT_NO_PATH
    if args.csv is None:
        sys.stdout.write(via_points_csv(path.q, irep.joint_names))
    else:
        write_via_points(args.csv, path.q, irep.joint_names)
    if args.report:
        from vcs.app.report.plan_runs import write_plan_report

        page = write_plan_report(args.report, roadmap, path, source=str(args.irep), ends=ends)
        print(f"report: {page}", file=sys.stderr)
    print(
        f"planned: {len(path.nodes)} roadmap nodes, {len(path.q)} via-points, length "
        f"{path.length:.4g} in q; the robot keeps {clearance_words(path.clearance)}",
        file=sys.stderr,
    )
    return 0


def _pair_end(row: dict[str, str], side: str, joints: tuple[str, ...], folder: Path):  # type: ignore[no-untyped-def]
    """One end of a --pairs row: the picture in column ``side`` (relative to the CSV's
    folder), or the commands in columns ``side_<joint>``."""
    from vcs.errors import InputError

    picture = (row.get(side) or "").strip()
    if picture:
        return _read_image(str(folder / picture))
    try:
        return np.array([float(row[f"{side}_{j}"]) for j in joints])
    except (KeyError, TypeError, ValueError):
        columns = ", ".join(f"{side}_{j}" for j in joints)
        raise InputError(
            f"--pairs row needs a {side} picture or the columns {columns} as numbers"
        ) from None


def _pair_text(row: dict[str, str], side: str, joints: tuple[str, ...]) -> str:
    """One end of a --pairs row as the row gives it, for the report: its picture, or
    ``q = (...)`` as written."""
    picture = (row.get(side) or "").strip()
    if picture:
        return picture
    return "q = (" + " ".join((row.get(f"{side}_{j}") or "?").strip() for j in joints) + ")"


def _plan_pairs(args: argparse.Namespace, irep, roadmap) -> int:  # type: ignore[no-untyped-def]
    """Plan every row of the --pairs CSV on one roadmap: the sightings are loaded and the
    obstacles segmented once. Writes ``pair-<row>.csv`` per planned pair and
    ``summary.csv`` (row, found, reason, length, via-points), and with --report a page of
    them all."""
    import csv
    import io

    from vcs.app.report.plan_runs import PairOutcome, write_pairs_report
    from vcs.errors import FileFormatError, InputError
    from vcs.io.atomic import atomic_write
    from vcs.io.untrusted import read_capped
    from vcs.io.via_points import write_via_points

    source = Path(args.pairs)
    try:
        # Read as every stranger's file is: a FIFO refused, not waited on; the size capped.
        text = read_capped(source, "pairs CSV", _MAX_PAIRS_BYTES).decode("utf-8")
        rows = list(csv.DictReader(io.StringIO(text, newline="")))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"{source}: cannot read the pairs ({exc})") from None
    if not rows:
        raise InputError(f"{source}: no pairs (a header row and one row per pair)")
    out = Path(args.out)
    summary = io.StringIO()
    table = csv.writer(summary, lineterminator="\n")
    table.writerow(["row", "found", "reason", "length", "via_points"])
    outcomes = []
    for number, row in enumerate(rows, start=1):
        ends = _pair_text(row, "start", irep.joint_names), _pair_text(row, "goal", irep.joint_names)
        try:
            # A bad row (a missing picture, a word for a number) fails that row alone.
            start = _pair_end(row, "start", irep.joint_names, source.parent)
            goal = _pair_end(row, "goal", irep.joint_names, source.parent)
            path = roadmap.plan(start, goal, mode=args.mode)
        except PlanningError as exc:
            table.writerow([number, "no", str(exc.reason), "", ""])
            outcomes.append(
                PairOutcome(
                    number,
                    *ends,
                    reason=str(exc.reason),
                    message=str(exc),
                    side=exc.side,
                    start_value=start,
                    goal_value=goal,
                    silhouettes=exc.silhouettes,
                )
            )
            print(f"pair {number}: no plan ({exc.reason}): {exc}", file=sys.stderr)
            continue
        except (InputError, FileFormatError, FileNotFoundError) as exc:
            table.writerow([number, "no", "bad_input", "", ""])
            outcomes.append(PairOutcome(number, *ends, reason="bad_input", message=str(exc)))
            print(f"pair {number}: {exc}", file=sys.stderr)
            continue
        write_via_points(out / f"pair-{number:04d}.csv", path.q, irep.joint_names)
        table.writerow([number, "yes", "", f"{path.length:.6g}", len(path.q)])
        outcomes.append(PairOutcome(number, *ends, path=path, start_value=start, goal_value=goal))
    data = summary.getvalue().encode()

    def write(fh: BinaryIO) -> None:
        fh.write(data)

    atomic_write(out / "summary.csv", write)
    found = sum(p.path is not None for p in outcomes)
    if args.report:
        page = write_pairs_report(
            args.report, roadmap, outcomes, source=str(args.irep), pairs_file=str(source)
        )
        print(f"report: {page}", file=sys.stderr)
    print(f"planned {found} of {len(rows)} pairs; {out / 'summary.csv'}", file=sys.stderr)
    return 0 if found == len(rows) else EXIT_NO_PATH


# -- vcs dof ---------------------------------------------------------------------------------


def _dof(args: argparse.Namespace) -> int:
    from vcs.app.plots import scree_plot, vcs_scatter
    from vcs.app.report import write_summary
    from vcs.space.dimension import estimate_dof
    from vcs.space.isomap import Isomap
    from vcs.world import demo_scene, sample

    _output_folder(args.out, "--out")
    out = Path(args.out)
    scene = demo_scene(args.robot, obstacles=False)
    t0 = time.perf_counter()
    sightings = sample(scene, args.n, seed=args.seed, progress=not args.quiet)
    t_sample = time.perf_counter() - t0
    estimate = estimate_dof(sightings.images, max_dim=args.max_dim)
    t_dof = time.perf_counter() - t0 - t_sample
    iso = Isomap(n_neighbors=10, n_components=max(2, estimate.dof)).fit(sightings.images)
    joint_names = sightings.joint_names or ()  # always set once the sightings exist
    scree = scree_plot(
        estimate.residual_variance,
        estimate.dof,
        out / "scree.png",
        title=f"{args.robot}: residual variance",
    )
    scatter = vcs_scatter(iso.embedding_, sightings.q[:, 0], out / "vcs.png", label=joint_names[0])
    write_summary(
        out,
        {
            "robot": args.robot,
            "n_sightings": args.n,
            "joints": len(joint_names),
            "estimated_dof": estimate.dof,
            "confidence": estimate.confidence,
            "estimates": estimate.estimates,
            "residual_variance": estimate.residual_variance,
            "seconds": {"sighting": t_sample, "dof": t_dof},
            "figures": [str(scree), str(scatter)],
        },
    )
    rv = " ".join(f"{v:.4f}" for v in estimate.residual_variance)
    print(
        f"{args.robot}: {args.n} sightings in {t_sample:.1f} s; "
        f"estimated DOF = {estimate.dof} (confidence {estimate.confidence:.2f})"
    )
    print(f"residual variance d=1..{args.max_dim}: {rv}")
    print(f"evidence: {estimate.evidence}")
    print(f"figures: {scree}, {scatter}")
    return 0


# -- the parser ------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    from vcs.world import DEMOS, URDF_DEMOS

    parser = _Parser(
        prog="vcs", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", required=True)

    demo = sub.add_parser(
        "demo",
        help="the whole paper on a built-in simulated robot, with a report",
        description="Sighting, DOF estimate, VCS, maps, obstacle, roadmap, a planned path and "
        "its execution checked against ground truth; a report folder with index.html.",
    )
    demo.add_argument("robot", nargs="?", default="disk", choices=[*DEMOS, *URDF_DEMOS, "all"])
    demo.add_argument("--out", default="vcs-report", help="report folder (default vcs-report)")
    demo.add_argument("--n", type=_positive_int, default=None, help="sightings (default per robot)")
    demo.add_argument("--seed", type=_seed, default=0)
    demo.add_argument(
        "--quiet", action="store_true", help="no progress bars (the summary still prints)"
    )
    demo.add_argument(
        "--jobs",
        type=_positive_int,
        default=None,
        help="case studies at once for 'all', each in its own process (default: one per "
        "core, at most 4)",
    )
    demo.set_defaults(run=_demo)

    disc = sub.add_parser(
        "discover",
        help="your robot's pictures and commands in, its i-representation out",
        description="Run algorithm 1 on a folder of images (sorted by name) or a video, with "
        "a CSV of the commands q of each image (optional header row of joint names); or on a "
        "ROS bag's camera topic, each frame with the joint state nearest in time.",
    )
    disc.add_argument("--images", help="folder of images, or a video file")
    disc.add_argument("--q", help="CSV with one row of q per image")
    bag = disc.add_argument_group(
        "ROS bag input (instead of --images and --q; needs pip install 'visual-cspace[ros]')"
    )
    bag.add_argument("--bag", help="ROS 1 .bag file, or ROS 2 bag folder (sqlite3 or mcap)")
    bag.add_argument(
        "--image-topic",
        help="sensor_msgs/Image (rgb8, bgr8, rgba8, bgra8, mono8) or CompressedImage topic",
    )
    bag.add_argument("--joint-topic", help="sensor_msgs/JointState topic")
    bag.add_argument(
        "--joints",
        metavar="A,B,C",
        help="joints to take, by name, in this order (default: all of the first joint state)",
    )
    bag.add_argument(
        "--max-lag",
        type=float,
        metavar="SECONDS",
        help="drop frames farther than this from every joint state (default: the median time "
        "between joint states)",
    )
    disc.add_argument("--out", required=True, help="i-representation file to write")
    defaults = DiscoverSettings()
    disc.add_argument("--dof", type=_positive_int, default=None, help="skip the DOF estimate")
    disc.add_argument("--n-neighbors", type=_positive_int, default=defaults.n_neighbors)
    disc.add_argument(
        "--geodesics",
        choices=get_args(Geodesics),
        default=defaults.geodesics,
        help="geodesics across the graph's triangles (default) or along its edges (the paper's)",
    )
    disc.add_argument(
        "--neighbourhoods",
        choices=get_args(NeighbourhoodSource),
        default=defaults.neighbourhoods,
        help="which sightings the graph joins: nearest commands, measured by image distance "
        "(default), or nearest images (the paper's)",
    )
    disc.add_argument(
        "--axes",
        choices=get_args(Axes),
        default=defaults.axes,
        help="Isomap's coordinates without harmonics (default), or the leading ones (the paper's)",
    )
    disc.add_argument(
        "--disconnected",
        choices=get_args(Disconnected),
        default=defaults.disconnected,
        help="when the neighbourhood graph falls apart: stop (default), or join its pieces",
    )
    disc.add_argument(
        "--smoothing",
        type=float,
        default=defaults.smoothing,
        help=f"strength of the VCS's tangent smoothing (default {defaults.smoothing:g}); 0 keeps "
        "Isomap's coordinates",
    )
    disc.add_argument(
        "--picture-epochs",
        type=_positive_int,
        default=defaults.picture_epochs,
        help="training budget of the picture model, where one is trained (default "
        f"{defaults.picture_epochs}); more locates joints that change few pixels more precisely",
    )
    disc.add_argument(
        "--periods",
        default="auto",
        metavar="auto|none|NAME=PERIOD,...",
        help="the joints that turn full circles: found from the commands and pictures "
        "(auto, the default), none, or each one's period, as wrist=6.2832",
    )
    disc.add_argument("--seed", type=_seed, default=defaults.random_state)
    disc.add_argument("--quiet", action="store_true")
    disc.set_defaults(run=_discover)

    plan = sub.add_parser(
        "plan",
        help="plan around obstacles given as pictures; q via-points as CSV",
        description="Plan on an i-representation. Each --obstacle is a picture of the "
        "workspace with obstacles, or comma-separated pictures with the robot moved between "
        "them. Start and goal are pictures of the robot or joint values. Offline: poses are "
        "checked against the nearest sightings' silhouettes, no robot is moved.",
    )
    plan.add_argument("irep", help="i-representation file (vcs discover)")
    plan.add_argument("--obstacle", action="append", default=[], metavar="IMG[,IMG...]")
    plan.add_argument("--start", help="picture of the robot at the start")
    plan.add_argument("--start-q", type=float, nargs="+", help="start joint values")
    plan.add_argument("--goal", help="picture of the robot at the goal")
    plan.add_argument("--goal-q", type=float, nargs="+", help="goal joint values")
    for side in ("start", "goal"):
        plan.add_argument(
            f"--{side}-q-joint",
            action="append",
            metavar="NAME=VALUE",
            help=f"with --{side} IMAGE: this joint's value as a command, for a joint the "
            "picture cannot place (repeat for more)",
        )
    plan.add_argument("--mode", choices=["lazy", "eager"], default="lazy")
    plan.add_argument("--interpolate", choices=["q", "v"], default="q")
    plan.add_argument("--csv", help="write the via-points here instead of stdout")
    plan.add_argument(
        "--report",
        help="folder for a report of the plan: index.html (the sightings, DOF, VCS, obstacles, "
        "the start and goal as given, the route and its frames; or why there is none; with "
        "--pairs, every route and each pair's outcome in words) and summary.json",
    )
    plan.add_argument(
        "--pairs",
        help="CSV of many start/goal pairs planned on one roadmap: a header, then per row "
        "start and goal pictures (columns start, goal; paths relative to the CSV) or commands "
        "(columns start_<joint>, goal_<joint>)",
    )
    plan.add_argument("--out", help="folder for --pairs: pair-<row>.csv and summary.csv")
    plan.add_argument(
        "--margin",
        type=_pixels,
        default=1,
        help="pixels the roadmap's poses keep from the obstacles (default 1); the start and "
        "goal are tested as pictured",
    )
    plan.set_defaults(run=_plan)

    dof = sub.add_parser("dof", help="estimate the degrees of freedom of a built-in robot")
    dof.add_argument("--robot", choices=[*DEMOS, *URDF_DEMOS], default="arm2")
    dof.add_argument("--n", type=_positive_int, default=2000, help="number of sightings")
    dof.add_argument("--max-dim", type=_positive_int, default=6)
    dof.add_argument("--seed", type=_seed, default=0)
    dof.add_argument("--out", default="vcs-report", help="folder for the figures")
    dof.add_argument("--quiet", action="store_true", help="no progress bars")
    dof.set_defaults(run=_dof)
    return parser


def _show_vcs_warning(message, category, filename, lineno, file=None, line=None):  # type: ignore[no-untyped-def]
    """vcs's own warnings as one line a person reads; others as Python shows them."""
    if issubclass(category, (ObstaclePictureWarning, DofWarning, SightingsWarning)):
        print(f"vcs: warning: {message}", file=sys.stderr)
    else:
        _python_showwarning(message, category, filename, lineno, file, line)


_python_showwarning = warnings.showwarning


def main(argv: list[str] | None = None) -> int:
    for stream in (sys.stdout, sys.stderr):
        # A name from a file may hold a lone surrogate (undecodable bytes): printed escaped,
        # not a UnicodeEncodeError at the end of a run.
        reconfigure = getattr(stream, "reconfigure", None)
        if reconfigure is not None:
            reconfigure(errors="backslashreplace")
    args = build_parser().parse_args(argv)
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _show_vcs_warning
            return int(args.run(args))
    except PlanningError as exc:
        print(f"vcs: no plan ({exc.reason}): {exc}", file=sys.stderr)
        return EXIT_NO_PATH
    except (VcsError, OSError) as exc:
        print(f"vcs: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except MemoryError:
        # What no budget foresaw: one line still, not a traceback.
        print(
            "vcs: error: ran out of memory; give fewer or smaller pictures (or a machine with "
            "more memory)",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    raise SystemExit(main())
