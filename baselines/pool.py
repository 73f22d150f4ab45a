"""Jobs of an evaluation side by side, in worker processes: the cores of the machine, one job each.

A batched job (:class:`baselines.jobs.Job`) steps its envs from Python at every control step, and
at the batch sizes of an evaluation (100 seeds) that Python, not the compiled kernels, is most of
its time: one process keeps one core busy. :func:`run_jobs` runs the jobs of one evaluation in
``workers`` processes at once, each job whole in one of them, and returns their results in the
jobs' order. A job's runs do not depend on the process it ran in (the simulator, the scripted
policies, the metrics and an exported policy are compiled float64, the same in any process), so
``workers`` changes the wall time and nothing else; ``tests/test_pool.py`` checks it bit for bit.

A worker is a fresh interpreter (``python -m baselines.pool``, never a fork of a parent that may
hold torch or threads) with the parent's ``sys.path`` and working folder; it reads pickled jobs on
its stdin and writes pickled results on its stdout, and has ``cores // workers`` numba threads, so
the parallel kernels of large batches do not oversubscribe the cores. A job whose policy factory
does not pickle (a torch model, a closure) runs in this process, beside the workers. Ctrl-C (the
workers ignore it) or an error kills the workers and is raised here; no file or semaphore is left.
"""

from __future__ import annotations

import argparse
import os
import pickle
import queue
import signal
import subprocess
import sys
import threading
import time


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity where the OS says it), at least 1."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # not on Linux
        return max(os.cpu_count() or 1, 1)


def check_workers(value: int | None) -> int:
    """``--workers``: None means :func:`available_cores`; otherwise an integer >= 1."""
    if value is None:
        return available_cores()
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"workers must be an integer >= 1 (processes running jobs at once), got {value!r}")
    return value


def add_workers_flag(ap) -> None:
    """``--workers N`` on an evaluation CLI's parser (``baselines.evaluate``, ``baselines.suite``,
    ``train.evaluate``): default the available cores."""

    def workers(text: str) -> int:
        try:
            return check_workers(int(text))
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}") from None

    ap.add_argument(
        "--workers",
        type=workers,
        metavar="N",
        help="processes running jobs at once, one job each; the results are the same for any N "
        f"(default: the cores available, {available_cores()} here)",
    )


def _portable(job) -> bool:
    """Whether ``job`` can run in a worker: its factory (if any) pickles."""
    if job.factory is None:
        return True
    try:
        pickle.dumps(job.factory)
    except Exception:  # noqa: BLE001 - whatever a factory's pickling raises, it stays here
        return False
    return True


#: Fewer runs than this in all run here whatever ``workers`` says: a worker takes about 3 s to start
#: (interpreter, imports, kernels), the time of some 20 medium runs of one job.
MIN_RUNS = 40

_READY = b"R"  # a worker's first byte: it has started, imported the evaluator and loaded its kernels


class _Worker:
    """One worker process and the thread that feeds it jobs from ``todo`` and puts
    ``(n, result, error)`` on ``ended``."""

    def __init__(self, threads: int, todo: queue.SimpleQueue, ended: queue.SimpleQueue, jobs, record):
        path = os.pathsep.join(p if p else os.getcwd() for p in sys.path)  # where the parent finds modules
        self.ran: list[int] = []  # the jobs this worker ran, in turn
        self.killed = False
        self.process = subprocess.Popen(
            [sys.executable, "-m", "baselines.pool", str(threads)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            env={**os.environ, "PYTHONPATH": path},
        )
        self.thread = threading.Thread(target=self._feed, args=(todo, ended, jobs, record), daemon=True)
        self.thread.start()

    def _feed(self, todo, ended, jobs, record) -> None:
        n = None
        try:
            if self.process.stdout.read(1) != _READY:  # started, imported, warmed up: only now claim a job
                raise EOFError
            while True:
                try:
                    n = todo.get_nowait()
                except queue.Empty:
                    break
                pickle.dump((jobs[n], record[n]), self.process.stdin)
                self.process.stdin.flush()
                ok, value = pickle.load(self.process.stdout)
                self.ran.append(n)
                ended.put((n, value, None) if ok else (n, None, value))
        except Exception as exc:  # noqa: BLE001 - every failure is the parent's to raise
            if self.killed:  # the parent is done with us: nothing to say
                return
            if isinstance(exc, (OSError, EOFError, ValueError, pickle.UnpicklingError)):
                what = "did not start" if n is None else f"running job {n + 1} ended"
                exc = RuntimeError(f"a worker {what} (exit code {self.process.poll()})")
            ended.put((n, None, exc))
            return
        try:
            self.process.stdin.close()  # the worker ends at the end of its input
        except OSError:  # it ended already: every job it took has been reported
            pass

    def kill(self) -> None:
        self.killed = True
        self.process.kill()
        self.process.wait()
        for pipe in (self.process.stdin, self.process.stdout):
            try:
                pipe.close()
            except OSError:
                pass


def run_jobs(jobs: list, record: list[bool], workers: int = 1, bar=None, here: bool = True, run=None) -> list:
    """``run_job(job, record)`` of every job, in the jobs' order: ``(runs, trajectory arrays, sim)``.

    :param workers: processes at once: this one and ``workers - 1`` worker processes, all taking
        jobs from one queue (this process does not wait for a worker to start); 1, or jobs of fewer
        than :data:`MIN_RUNS` runs in all, run every job here, one after another (with ``bar``'s
        live ticks on a terminal).
    :param bar: a :class:`baselines.evaluate._Progress`: a line per job as it starts (one process)
        or as it ends (workers).
    :param here: whether this process takes jobs from the queue too; False: it runs only the jobs
        that cannot leave it, and the workers all the others.
    :param run: what runs a job in this process (default :func:`baselines.jobs.run_job`; a worker
        always runs that one)."""
    from .jobs import run_job as default

    run_job = default if run is None else run
    helpers = min(workers, len(jobs)) - 1
    small = sum(len(job.seeds) for job in jobs) < MIN_RUNS
    if helpers < 1 or small or not any(_portable(job) for job in jobs):  # one process: one job after another
        out = []
        for n, (job, rec) in enumerate(zip(jobs, record, strict=True)):
            if bar:
                bar(n, job)
            out.append(run_job(job, record=rec, progress=bar and bar.tick))
        return out
    threads = max(1, available_cores() // (helpers + 1))
    local = [n for n, job in enumerate(jobs) if not _portable(job)]
    todo: queue.SimpleQueue = queue.SimpleQueue()
    for n in sorted(set(range(len(jobs))) - set(local), key=lambda n: jobs[n].factory is None):
        todo.put(n)  # learned policies first: their steps cost more
    ended: queue.SimpleQueue = queue.SimpleQueue()
    results: dict[int, tuple] = {}
    started = time.perf_counter()

    def take(n: int, result: tuple) -> None:
        results[n] = result
        if bar:
            bar.ended(len(results), jobs[n], time.perf_counter() - started)

    import numba

    pool, previous = [], numba.get_num_threads()
    numba.set_num_threads(min(threads, previous))  # this process's share too
    try:
        pool = [_Worker(threads, todo, ended, jobs, record) for _ in range(helpers)]
        for n in local:  # the jobs that cannot leave this process, then the queue's, beside the workers
            take(n, run_job(jobs[n], record=record[n]))
        while here:
            try:
                n = todo.get_nowait()
            except queue.Empty:
                break
            take(n, run_job(jobs[n], record=record[n]))
            while True:  # what the workers finished meanwhile
                try:
                    n, result, error = ended.get_nowait()
                except queue.Empty:
                    break
                if error is not None:
                    raise error
                take(n, result)
        while len(results) < len(jobs):
            try:  # in short waits, so that Ctrl-C is seen at once
                n, result, error = ended.get(timeout=0.2)
            except queue.Empty:
                continue
            if error is not None:
                raise error
            take(n, result)
    finally:
        numba.set_num_threads(previous)
        for worker in pool:  # every result is in (or none is wanted): a worker holds nothing of ours
            worker.kill()
    if bar:
        bar.done()
    return [results[n] for n in range(len(jobs))]


def _serve(threads: int) -> int:
    """A worker (``python -m baselines.pool THREADS``): pickled ``(job, record)`` pairs in on stdin,
    pickled ``(True, result)`` or ``(False, error)`` out on stdout, until stdin ends."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    import numba

    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    source, sink = sys.stdin.buffer, sys.stdout.buffer
    sys.stdout = sys.stderr  # a policy that prints does not write into the results
    import vs_formation_env as vfe
    from baselines.jobs import Job, run_job

    warm = vfe.get_scenario("paper_set1", time_limit=0.05)  # five steps of C1: the kernels loaded before a job is taken
    run_job(Job("warm-up", [warm], [0], "c1", warm.path_law, warm.dt), record=False)
    sink.write(_READY)
    sink.flush()
    while True:
        try:
            job, record = pickle.load(source)
        except EOFError:
            return 0
        try:
            answer = (True, run_job(job, record=record))
        except Exception as exc:  # noqa: BLE001 - the parent raises it
            answer = (False, exc)
        try:
            data = pickle.dumps(answer)
        except Exception as exc:  # noqa: BLE001 - an error that does not pickle: its text
            data = pickle.dumps((False, RuntimeError(f"{type(exc).__name__} in a worker: {answer[1]!r}")))
        sink.write(data)
        sink.flush()


if __name__ == "__main__":
    sys.exit(_serve(int(sys.argv[1])))
