"""The ``torchlatent`` command: run, resume, sweep and plot experiments; drive a study from
outside (study / ask / tell / status); regenerate demos."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="torchlatent", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run one experiment from a YAML config")
    run.add_argument("config", help="YAML config file")
    run.add_argument("overrides", nargs="*", help="dotted key=value overrides, e.g. seed=3 method.name=reps")
    run.add_argument("--resume", action="store_true", help="continue the run in output.dir")
    run.add_argument("--overwrite", action="store_true", help="replace a run already in output.dir")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    sweep = sub.add_parser("sweep", help="run sweep.methods x sweep.seeds in parallel processes (resumable)")
    sweep.add_argument("config")
    sweep.add_argument("overrides", nargs="*")
    suggest = sub.add_parser("suggest", help="print the trajectory a run would execute next, executing nothing")
    suggest.add_argument("run_dir")
    suggest.add_argument("--out", default=None, help="also write it to this CSV file")
    render = sub.add_parser("render", help="picture or video of the best rollout of a feeding run")
    render.add_argument("run_dir")
    render.add_argument("--out", default=None, help="a .png or .mp4 file (default RUN_DIR/best.mp4)")
    study = sub.add_parser("study", help="create a study whose trials your own code executes (then ask / tell)")
    study.add_argument("config")
    study.add_argument("overrides", nargs="*")
    ask = sub.add_parser("ask", help="the next trial(s) of a study: prints their numbers")
    ask.add_argument("run_dir")
    ask.add_argument("--n", type=int, default=1, help="trials to ask for (pending ones first)")
    ask.add_argument("--out", default=None,
                     help="write the trajectory as CSV (phase + one column per DoF); with --n > 1, one file per "
                          "trial named OUT_<trial>.csv")
    tell = sub.add_parser("tell", help="the reward of a trial of a study")
    tell.add_argument("run_dir")
    tell.add_argument("trial", type=int)
    tell.add_argument("reward", help="the measured reward (a finite number)")
    tell.add_argument("--executed", default=None, help="CSV of the executed trajectory (same columns as ask --out)")
    tell.add_argument("--info", default=None, help='JSON object of extras, e.g. \'{"distance_m": 0.004}\'')
    status = sub.add_parser("status", help="trials, best and pending trials of a study")
    status.add_argument("run_dir")
    plot = sub.add_parser("plot", help="redraw the figures of a finished run")
    plot.add_argument("run_dir")
    demos = sub.add_parser("demos", help="generate feeding demonstrations the way the shipped set was made")
    demos.add_argument("--out", default="feeding_demos.npz", help="output .npz (default: ./feeding_demos.npz)")
    demos.add_argument("--n", type=int, default=50)
    demos.add_argument("--seed", type=int, default=0)
    demos.add_argument("--robot", default="wam", help="wam, panda or the path of an MJCF feeding scene (default wam)")
    demos.add_argument("--ee", default=None, help="the ee site or body of a scene file (default ee)")
    return parser


def main(argv: list[str] | None = None) -> int:
    from torchlatent.tasks.base import StopRun

    args = _parser().parse_args(argv)
    if os.getcwd() not in sys.path:  # user tasks "module:Class" next to the config; never ahead of libraries
        sys.path.append(os.getcwd())
    try:
        return _dispatch(args)
    except StopRun as err:
        print(f"torchlatent: stopped: {err}", file=sys.stderr)
        return 1
    except (ValueError, OSError, RuntimeError) as err:
        print(f"torchlatent: error: {' '.join(str(err).split())}", file=sys.stderr)  # one line
        return 2
    except KeyboardInterrupt:
        print("torchlatent: interrupted; every finished rollout is on disk (continue with --resume)", file=sys.stderr)
        return 130


def _dispatch(args) -> int:
    from torchlatent.cli.config import load_config

    if args.command == "run":
        from torchlatent.cli.runner import run_experiment

        config = load_config(args.config, args.overrides)
        summary = run_experiment(config, resume=args.resume, overwrite=args.overwrite, progress=not args.quiet)
        print(json.dumps(summary, indent=2))
        print(f"results in {config['output']['dir']}")
    elif args.command == "sweep":
        from torchlatent.cli.sweep import run_sweep

        config = load_config(args.config, args.overrides)
        for line in run_sweep(config):
            print(line)
    elif args.command == "suggest":
        from torchlatent.cli.runner import suggest_next
        from torchlatent.tasks.interactive import write_trajectory

        trajectory = suggest_next(Path(args.run_dir))
        if trajectory is None:
            print("the run has used its whole budget: nothing to execute next")
            return 0
        names = [f"q{j}" for j in range(trajectory.shape[1])]
        if args.out:
            from torchlatent.study.run_directory import RunDirectory

            RunDirectory(args.run_dir).check_not_run_file(args.out, "--out")
            write_trajectory(Path(args.out), trajectory, names)
        write_trajectory(sys.stdout, trajectory, names)
    elif args.command == "render":
        from torchlatent.cli.runner import render_best

        print(render_best(Path(args.run_dir), Path(args.out) if args.out else Path(args.run_dir) / "best.mp4"))
    elif args.command in ("study", "ask", "tell", "status"):
        return _study_command(args)
    elif args.command == "plot":
        from torchlatent.cli.runner import replot

        for path in replot(Path(args.run_dir)):
            print(path)
    elif args.command == "demos":
        from torchlatent.tasks.feeding import make_default_demos

        out = Path(args.out)
        demos = make_default_demos(out, n=args.n, seed=args.seed, robot=args.robot, ee=args.ee)
        print(f"wrote {tuple(demos.shape)} demonstrations to {out}")
    return 0


def _study_command(args) -> int:
    from torchlatent.study.study import Study
    from torchlatent.tasks.interactive import read_trajectory, write_trajectory

    if args.command == "study":
        from torchlatent.cli.config import load_config
        from torchlatent.cli.runner import create_study

        config = load_config(args.config, args.overrides)
        study = create_study(config)
        print(f"study in {config['output']['dir']}: {study.spec['method']}, {len(study.data)} demos, "
              f"budget {study.budget} trials; next: torchlatent ask {config['output']['dir']}")
        return 0
    if args.command == "status":
        study = Study.load(args.run_dir, read_only=True)
        best = study.best_trial
        failed = sum(t.state == "failed" for t in study.trials)
        print(f"method {study.spec['method']}, seed {study.spec['seed']}: {study.n_finished} finished "
              f"({failed} failed) of {study.budget} trials")
        if best is not None:
            extras = "".join(f", {k} {v!r}" for k, v in best.info.items() if k in study.spec["metric_names"])
            print(f"best: trial {best.number} ({best.phase}), reward {best.reward!r}{extras}")
        print("pending: " + (" ".join(str(t.number) for t in study.pending) or "none"))
        return 0
    study = Study.load(args.run_dir)
    names = [f"q{j}" for j in range(study.data.trajectories[0].shape[1])]
    if args.command == "ask":
        if args.out:
            study.storage.run.check_not_run_file(args.out, "--out")
        trials = study.ask(args.n)
        for trial in trials:
            line = f"{trial.number} {trial.phase}"
            if args.out:
                out = Path(args.out)
                path = out if args.n == 1 else out.with_name(f"{out.stem}_{trial.number}{out.suffix or '.csv'}")
                study.storage.run.check_not_run_file(path, "--out")
                write_trajectory(path, trial.trajectory, names)
                line += f" {path}"
            print(line)
        return 0
    try:
        reward = float(args.reward)
    except ValueError:
        raise ValueError(f"reward must be a number, got {args.reward!r}") from None
    executed = read_trajectory(Path(args.executed), names) if args.executed else None
    try:
        info = json.loads(args.info) if args.info else None
    except json.JSONDecodeError as err:
        raise ValueError(f"--info is not valid JSON ({err})") from None
    if info is not None and not isinstance(info, dict):
        raise ValueError("--info must be a JSON object")
    if executed is not None:
        info = {**(info or {}), **_task_metrics(Path(args.run_dir), executed, reward, info or {})}
    trial = study.tell(args.trial, reward, executed, info)
    print(f"trial {trial.number}: reward {trial.reward!r} recorded ({study.n_finished} finished)")
    return 0


def _task_metrics(run_dir: Path, executed, reward: float, info: dict) -> dict:
    """The metrics the study's task declares, computed from the executed trajectory where the
    robot side did not report them (feeding: distance_m, score); none for external tasks and
    for studies created from Python (no config.yaml). Building the task runs the code its
    config names: use --executed only on run directories you trust."""
    from torchlatent.cli.config import load_config
    from torchlatent.cli.runner import make_task
    from torchlatent.tasks.base import metrics_of

    if not (run_dir / "config.yaml").is_file():
        return {}
    config = load_config(run_dir / "config.yaml")
    task = make_task(config)
    if task is None:
        return {}
    return {k: v for k, v in metrics_of(task, executed, reward, info).items() if v is not None}


if __name__ == "__main__":
    sys.exit(main())
