"""Method x seed grids, run by run on a local process pool or as Ray tasks; resumable.

Backends (``sweep.backend``): ``local`` runs ``sweep.workers`` runs at once in spawned worker
processes; ``ray`` runs each run as a Ray task, on the cluster at ``sweep.address`` (``auto`` or
``ray://HOST:PORT``; every node must have torchlatent installed and see ``output.dir``) or on a
local cluster of ``sweep.workers`` CPUs when no address is given. Both run the same function on
each run, so they write the same history.csv rows (wall times aside).
"""

from __future__ import annotations

import copy
import json
import multiprocessing
import signal
import threading
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from torchlatent.cli.config import ConfigError, apply_variant
from torchlatent.cli.runner import run_experiment


class SweepError(RuntimeError):
    """Some runs of a sweep failed (each was reported when it failed); the others finished."""


def sweep_runs(config: dict) -> list[tuple[str, dict]]:
    """(label, config) of every run of the grid; REPS runs once per ``sweep.reps_epsilons``.

    Run k of method m goes to ``output.dir/<label>/seed<k>``; with ``sweep.variants`` the grid is
    repeated per variant, in ``output.dir/<variant>/<label>/seed<k>`` (label ``<variant>/<label>``).
    """
    variants = config["sweep"]["variants"]
    if variants:
        runs = []
        for name in variants:
            variant = apply_variant(config, name)
            variant["output"]["dir"] = str(Path(config["output"]["dir"]) / name)
            runs += [(f"{name}/{label}", run) for label, run in sweep_runs(variant)]
        return runs
    runs = []
    for method in config["sweep"]["methods"]:
        variants = ([(f"reps-eps{e:g}", e) for e in config["sweep"]["reps_epsilons"]] if method == "reps"
                    else [(method, None)])
        for label, epsilon in variants:
            for seed in config["sweep"]["seeds"]:
                run = copy.deepcopy(config)
                run["seed"] = seed
                run["method"]["name"] = method
                if epsilon is not None:
                    run["method"]["reps"]["epsilon"] = float(epsilon)
                run["output"]["dir"] = str(Path(config["output"]["dir"]) / label / f"seed{seed}")
                runs.append((label, run))
    return runs


def run_one(config: dict) -> tuple[dict, bool]:
    """One run of a sweep: (its summary, whether it had finished before); an interrupted run is
    resumed from its last finished trial."""
    out = Path(config["output"]["dir"])
    if (out / "summary.json").exists():
        return json.loads((out / "summary.json").read_text()), True
    return run_experiment(config, resume=(out / "rollouts.jsonl").exists(), progress=False), False


def run_sweep(config: dict) -> Iterator[str]:
    """Run the grid on ``sweep.backend``; yields one progress line per run as it ends.

    Finished runs (summary.json present) are skipped and interrupted ones resumed, so running
    the same sweep again continues where it stopped. A failed run is reported with its error
    and the others go on.

    Raises:
        SweepError: after the last run, if any run failed.
        ConfigError: ``sweep.backend=ray`` without ray installed.
    """
    runs = sweep_runs(config)
    outcomes = _ray_outcomes(config, runs) if config["sweep"]["backend"] == "ray" else _local_outcomes(config, runs)
    failed = []
    for k, (label, run, result, error) in enumerate(outcomes, 1):
        head = f"[{k}/{len(runs)}] {label} seed {run['seed']}"
        if error is not None:
            failed.append(f"{label} seed {run['seed']}")
            yield f"{head}: FAILED: {type(error).__name__}: {error}"
        else:
            summary, before = result
            yield f"{head}: {describe(summary)}" + (" (finished before)" if before else "")
    if failed:
        raise SweepError(f"{len(failed)} of {len(runs)} runs failed ({', '.join(failed)}); the others are "
                         "finished: run the sweep again to retry the failed ones")


def _local_outcomes(config: dict, runs: list[tuple[str, dict]]):
    """(label, config, result, error) of each run as it ends, from a spawned process pool.

    Interrupted (Ctrl-C, or SIGTERM to this process alone), the workers are ended with it, so no
    run goes on writing behind a sweep that was stopped; every finished trial is on disk.
    """
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=config["sweep"]["workers"], mp_context=context)
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _interrupt) if main_thread else None
    try:
        futures = {pool.submit(run_one, run): (label, run) for label, run in runs}
        for future in as_completed(futures):
            error = future.exception()
            yield *futures[future], (None if error else future.result()), error
    except BaseException:
        _end_workers(pool)
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        if main_thread:  # None: the handler before was not installed from Python
            signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


def _interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def _end_workers(pool: ProcessPoolExecutor) -> None:
    """Terminate the pool's worker processes now (``terminate_workers`` from Python 3.14 on)."""
    terminate = getattr(pool, "terminate_workers", None)
    if terminate is not None:
        terminate()
        return
    for process in list((pool._processes or {}).values()):
        process.terminate()


def _ray_outcomes(config: dict, runs: list[tuple[str, dict]]):
    """(label, config, result, error) of each run as it ends, each run a Ray task."""
    try:
        import ray
    except ImportError:
        raise ConfigError('sweep.backend=ray needs ray: pip install "torchlatent[ray]"') from None
    address = config["sweep"]["address"] or None
    started = not ray.is_initialized()
    if started and address:
        ray.init(address=address)
    elif started:
        ray.init(num_cpus=config["sweep"]["workers"], include_dashboard=False)
    try:
        task = ray.remote(run_one).options(num_cpus=config["task"]["workers"])
        refs = {task.remote(run): (label, run) for label, run in runs}
        waiting = list(refs)
        while waiting:
            [done], waiting = ray.wait(waiting, num_returns=1)
            try:
                yield *refs[done], ray.get(done), None
            except ray.exceptions.RayError as err:
                yield *refs[done], None, getattr(err, "cause", None) or err
    finally:
        if started:
            ray.shutdown()


def describe(summary: dict) -> str:
    """One line of a run's summary: best distance (or reward) and executions to each goal."""
    if summary.get("best_distance_m") is not None:
        best = f"best {100 * summary['best_distance_m']:.2f} cm"
    else:
        best = f"best reward {summary['best_reward']:.4g}"
    goals = [f"{key[len('rollouts_to_'):]} " + ("not reached" if value is None else f"after {value} rollouts")
             for key, value in summary.items() if key.startswith("rollouts_to_")]
    return ", ".join([best, *goals])
