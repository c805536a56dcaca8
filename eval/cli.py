"""argparse types shared by the eval command lines: each names the bad value and what is allowed.

Imports no simulator, so `--help` and bad-input errors stay instant.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path


class DefaultsFormatter(argparse.HelpFormatter):
    """--help shows each option's default where it has one (not None / False) and its help does not already."""

    def _get_help_string(self, action):
        text = action.help or ""
        default = action.default
        if ("%(default)" in text or "default" in text.lower() or default is None or default is False
                or default == argparse.SUPPRESS
                or action.option_strings == [] or isinstance(action, argparse._HelpAction)):
            return text
        return f"{text} (default: %(default)s)" if text else "default: %(default)s"


def number(kind, low: float | None = None, inclusive: bool = True, what: str = "",
           high: float | None = None, high_inclusive: bool = True):
    """argparse type: `kind(text)` (int or float), finite, within [low, high] (open ends where not inclusive).

    >>> number(float, 0.0, False, "m/s")("0")
    Traceback (most recent call last):
    argparse.ArgumentTypeError: '0' must be > 0.0 (m/s)
    """
    suffix = f" ({what})" if what else ""

    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a{'n' if kind is int else ''} {kind.__name__}"
                                             f"{suffix}") from None
        if isinstance(v, float) and not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{text!r} is not finite{suffix}")
        if low is not None and (v < low or (v == low and not inclusive)):
            raise argparse.ArgumentTypeError(f"{text!r} must be {'>=' if inclusive else '>'} {low}{suffix}")
        if high is not None and (v > high or (v == high and not high_inclusive)):
            raise argparse.ArgumentTypeError(f"{text!r} must be {'<=' if high_inclusive else '<'} {high}{suffix}")
        return v
    parse.__name__ = kind.__name__  # argparse's own "invalid <name> value" messages stay readable
    return parse


def turn_rate_cap(text: str):
    """'off' -> None (no cap), else a float in (0, 1.0] rad/s (the policy's wz range)."""
    if text.strip().lower() == "off":
        return None
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is neither 'off' nor a number") from None
    if not (math.isfinite(v) and 0 < v <= 1.0):
        raise argparse.ArgumentTypeError(f"{text!r} must be 'off' or in (0, 1.0] rad/s (the policy's wz limit)")
    return v


def existing_file(text: str) -> str:
    if not Path(text).is_file():
        raise argparse.ArgumentTypeError(f"policy file {text!r} does not exist")
    return text


def existing_dir(text: str) -> Path:
    """argparse type of a folder that must exist (an input, e.g. earlier results)."""
    if not Path(text).is_dir():
        raise argparse.ArgumentTypeError(f"folder {text!r} does not exist")
    return Path(text)


def _nearest_existing_file(paths) -> Path | None:
    """The nearest existing one of `paths` (a path, then its parents) if it is a file, not a folder: mkdir would
    fail there."""
    p = next((p for p in paths if p.exists()), None)
    return p if p is not None and not p.is_dir() else None


def output_dir(text: str) -> Path:
    """argparse type of an output folder: not '', and neither it nor an existing parent is a file (mkdir would fail)."""
    if not text:
        raise argparse.ArgumentTypeError("'' is not a folder name: give the output folder")
    path = Path(text)
    if (p := _nearest_existing_file((path, *path.parents))) is not None:
        where = "" if p == path else f" (in {text!r})"
        raise argparse.ArgumentTypeError(f"{str(p)!r}{where} is an existing file, not a folder; "
                                         f"give a new or existing folder")
    return path


def output_file(text: str) -> Path:
    """argparse type of an output file (the --json of eval.tracking, slope_envelope, gia_filter): not '' nor a folder,
    and no existing parent is a file, so the write after a long run cannot fail on the path."""
    path = Path(text)
    if not text or path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is {'empty' if not text else 'a folder'}: give a file name, "
                                         f"e.g. {str(path / 'out.json') if text else 'out.json'!r}")
    # the nearest existing parent must be a folder (the missing ones are created)
    if (parent := _nearest_existing_file(path.parents)) is not None:
        raise argparse.ArgumentTypeError(f"{text!r}: {str(parent)!r} is a file, not a folder")
    return path


def command(text: str) -> tuple[float, float, float]:
    """'vx,vy,wz' inside the policy's command ranges (eval.slope_envelope.parse_command)."""
    from eval.slope_envelope import parse_command
    try:
        return parse_command(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def policy_gravity_error(path: str, gravity: str, flag: str = "--policy") -> str | None:
    """Why the policy at `path` cannot drive a `gravity` scene, or None. A TorchScript policy's card is read from
    its zip; a training checkpoint keeps its gravity in pickled infos, so it is loaded (torch) to check."""
    from scout_env.locomotion.policy import load_policy, trained_gravity

    trained = trained_gravity(path)
    if trained is None:
        try:
            load_policy(path, gravity=gravity)
        except ValueError as e:  # load_policy's message starts with the path already
            return f"{flag}: {e}" if str(e).startswith(str(path)) else f"{flag} {path}: {e}"
        return None
    if trained != gravity:
        return (f"{flag} {path} was trained for gravity {trained!r}, not {gravity!r}: "
                f"{'pass --gravity ' + trained + ' or ' if flag == '--policy' else 'give '}a policy trained for {gravity!r}")
    return None


def add_policy_arguments(p: argparse.ArgumentParser) -> None:
    """--gravity and --policy of a command that drives one policy in CPU MuJoCo (check them with
    `check_policy_arguments` after parsing)."""
    p.add_argument("--gravity", choices=("moon", "earth"), default="moon",
                   help="scene gravity; the shipped policy of that gravity drives unless --policy")
    p.add_argument("--policy", type=existing_file, default=None,
                   help="TorchScript policy or train.locomotion checkpoint (default: the shipped one for --gravity)")


def check_policy_arguments(p: argparse.ArgumentParser, a: argparse.Namespace) -> argparse.Namespace:
    """`a`, or a usage error when its --policy was trained for another --gravity."""
    if a.policy is not None and (why := policy_gravity_error(a.policy, a.gravity)):
        p.error(why)
    return a


# ---------------------------------------------------------------- studies over sweep folders
def sweep_study_parser(prog: str, description: str, stem: str) -> argparse.ArgumentParser:
    """The command line of a study that reads eval.sweep folders and writes STEM.md / STEM.png into --out."""
    ap = argparse.ArgumentParser(prog=prog, description=description, formatter_class=DefaultsFormatter)
    ap.add_argument("sweeps", nargs="+", type=Path, help="eval.sweep output folders (episodes under VARIANT/ROI/seedN)")
    ap.add_argument("--out", required=True, type=output_dir, help=f"where {stem}.md / .png go")
    ap.add_argument("--roi", default="A", choices=("A", "B", "C"), help="RoI to read")
    return ap


def read_sweeps(ap: argparse.ArgumentParser, sweeps) -> list[dict]:
    """Every finished episode under the folders (eval.report.load_episodes); a usage error names missing ones."""
    from eval.report import load_episodes

    missing = [str(p) for p in sweeps if not Path(p).is_dir()]
    if missing:
        ap.error(f"not a directory: {', '.join(missing)}")
    return [r for p in sweeps for r in load_episodes(p)]


def pose_metric(row: dict, key: str) -> float:
    """A metric of one episode; a ground-truth (`paper`) episode maps every frame at the true pose, so a pose-error key
    it lacks (summaries before session 25 have none, none has a yaw error) reads 0."""
    from eval.report import _num

    if key.startswith("pose_") and row.get(key) is None and row["variant"] == "paper":
        return 0.0
    return _num(row, key)


def renav_goal_share(row: dict) -> float:
    """The share of its re-navigation goals an episode reached (NaN where it planned none)."""
    from eval.report import _num

    n = _num(row, "renav_targets")
    return _num(row, "renav_targets_reached") / n if n else math.nan


def run_sweep_study(ap: argparse.ArgumentParser, argv, stem: str, group, empty, md, figure):
    """The main() of a sweep study: read the folders, group the RoI's rows (`group(rows, roi)`), refuse a study with
    nothing to compare (`empty(groups)` says what is missing, or None), write STEM.md / STEM.png; returns the groups."""
    args = ap.parse_args(argv)
    rows = read_sweeps(ap, args.sweeps)
    try:
        groups = group(rows, args.roi)
    except ValueError as e:
        ap.error(str(e))
    missing = empty(groups)
    if missing:
        ap.error(f"{missing} of RoI-{args.roi} under {', '.join(map(str, args.sweeps))}")
    write_study(args.out, stem, md(groups, args.roi), figure(groups, args.roi))
    return groups


def write_study(out: Path, stem: str, md: str, fig) -> None:
    """OUT/STEM.md and OUT/STEM.png, and the table on stdout."""
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{stem}.md").write_text(md)
    fig.savefig(out / f"{stem}.png", dpi=110)
    print(md)
    print(f"wrote {out / f'{stem}.md'} and {out / f'{stem}.png'}")
