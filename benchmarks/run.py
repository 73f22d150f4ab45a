"""Every speed figure of docs/speed.md, each against its peer in the same run, in paired blocks.

    python benchmarks/run.py                # every figure (about 2 min); writes benchmarks/results.json
    python benchmarks/run.py --quick        # the same figures from shorter blocks, under 2 minutes
                                            # (into benchmarks/results-scratch.json: not the committed file)
    python benchmarks/run.py --contended    # adds B = 1024 and training speed beside two busy processes
    python benchmarks/run.py --scaling      # adds cost per env-step over N robots x M obstacles
    python benchmarks/run.py --readme       # rewrites the speed table of docs/speed.md from results.json

Each figure alternates short blocks of ours and of the peer (this machine's speed drifts within
seconds, and both sides should see the same drift): every pair of blocks gives a ratio, and the
table shows the median rates, the median paired ratio and the range of the ratios. The peers need
``pip install -e ".[bench]"`` (vmas, mpe2, supersuit); a figure whose peer is missing is skipped
with a note. The ratios are scales, not like-for-like contests where the peers' tasks differ
(VMAS simulates lidar and forces, we a kinematic formation and its controller).
"""

from __future__ import annotations

import argparse
import datetime
import json
import multiprocessing
import os
import pathlib
import platform
import sys
import time
from collections.abc import Callable

# OpenMP threads that spin after their work (torch's; numba's omp layer) would steal the cores the
# other side of a pair needs. Passive waiting, set before either library loads, treats both alike.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))  # the sibling benchmark modules

import batched_closed_loop as closed_loop  # noqa: E402
import env_vs_mpe2  # noqa: E402
import ppo_throughput  # noqa: E402

import vs_formation_env as vfe  # noqa: E402
from vs_formation_env.io import write_json  # noqa: E402

RESULTS = HERE / "results.json"
#: Where a --quick run, or a run with a peer missing, writes by default (not committed: .gitignore).
SCRATCH = HERE / "results-scratch.json"
SPEED_PAGE = HERE.parent / "docs" / "speed.md"  # the page whose table --readme rewrites
START, END = "<!-- speed table: benchmarks/run.py --readme -->", "<!-- end of speed table -->"


# ---- the pairing --------------------------------------------------------------------------------
def paired(ours: Callable[[], float], peer: Callable[[], float], repeats: int) -> dict:
    """Alternate ``repeats`` blocks of each side (each call returns a rate); the medians and ratios."""
    mine, theirs = [], []
    for _ in range(repeats):
        mine.append(ours())
        theirs.append(peer())
    ratios = np.array(mine) / np.array(theirs)
    return {
        "ours": float(np.median(mine)),
        "peer": float(np.median(theirs)),
        "ratio": float(np.median(ratios)),
        "ratio_range": [float(ratios.min()), float(ratios.max())],
        "blocks": repeats,
    }


def _have(module: str) -> bool:
    try:
        __import__(module)
    except ImportError:
        return False
    return True


# ---- the figures --------------------------------------------------------------------------------
def closed_loop_vs_vmas(batch: int, steps: int, repeats: int) -> dict:
    ours, peer = closed_loop.ClosedLoop(batch), closed_loop.VmasLoop(batch)
    return paired(lambda: ours.block(steps), lambda: peer.block(max(5, steps // 10)), repeats)


def closed_loop_vs_jaxmarl(batch: int, steps: int, repeats: int) -> dict:
    ours, peer = closed_loop.ClosedLoop(batch), closed_loop.JaxMarlLoop(batch)
    return paired(lambda: ours.block(steps), lambda: peer.block(steps), repeats)


def parallel_env_vs_mpe2(steps: int, repeats: int) -> dict:
    return paired(env_vs_mpe2.ours_block(steps), env_vs_mpe2.peer_block(steps), repeats)


def _gym_block(env, steps: int) -> Callable[[], float]:
    action = np.tile(np.array([0.2 / 0.7, 0.1 / 3.0], dtype=np.float32), 3)

    def block() -> float:
        t0 = time.perf_counter()
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(action)
            if term or trunc:
                env.reset(seed=0)
        return steps / (time.perf_counter() - t0)

    env.reset(seed=0)
    block()  # compile
    return block


def gym_env_vs_mpe2(steps: int, repeats: int) -> dict:
    import gymnasium

    env = gymnasium.make("vs_formation_env/Formation-v0", scenario=closed_loop.scenario())
    return paired(_gym_block(env, steps), env_vs_mpe2.peer_block(steps), repeats)


def vector_env_vs_sync(batch: int, steps: int, repeats: int) -> dict:
    import gymnasium

    kw = {"scenario": "random_medium_train", "action_mode": "residual"}
    mk = gymnasium.make_vec
    ours = mk("vs_formation_env/Formation-v0", num_envs=batch, vectorization_mode="vector_entry_point", **kw)
    sync = mk("vs_formation_env/Formation-v0", num_envs=batch, vectorization_mode="sync", **kw)

    def block_of(envs, n):
        actions = np.zeros(envs.action_space.shape, dtype=np.float32)

        def block() -> float:
            t0 = time.perf_counter()
            for _ in range(n):
                envs.step(actions)
            return batch * n / (time.perf_counter() - t0)

        envs.reset(seed=0)
        envs.step(actions)
        return block

    return paired(block_of(ours, steps), block_of(sync, max(2, steps // 20)), repeats)


def ppo_vs_supersuit_mpe2(slots: int, rollouts: int, repeats: int) -> dict:
    return paired(
        lambda: ppo_throughput.rate(ppo_throughput.ours, slots, rollouts),
        lambda: ppo_throughput.rate(ppo_throughput.theirs, slots, rollouts),
        repeats,
    )


def _supersuit_ours(slots: int):
    import supersuit as ss
    from stable_baselines3.common.vec_env import VecMonitor

    env = vfe.parallel_env("random_medium_train", action_mode="residual")
    venv = ss.pettingzoo_env_to_vec_env_v1(env)
    return VecMonitor(ss.concat_vec_envs_v1(venv, slots // 3, num_cpus=0, base_class="stable_baselines3"))


def ppo_vs_supersuit_same_env(slots: int, rollouts: int, repeats: int) -> dict:
    return paired(
        lambda: ppo_throughput.rate(ppo_throughput.ours, slots, rollouts),
        lambda: ppo_throughput.rate(_supersuit_ours, slots, rollouts),
        repeats,
    )


def evaluation_vs_single_env(batch: int, single: int, repeats: int) -> dict:
    """Episodes/s of C1 on the medium test fields to their ends: the batched rollout over ``batch``
    fields against one ParallelEnv at a time over the first ``single`` of them."""
    fields = [vfe.get_scenario(f"random_medium_test_{1000000 + k}") for k in range(batch)]
    sim = vfe.FormationSim(fields, n_envs=batch)
    policy = vfe.C1Policy()

    def batched() -> float:
        t0 = time.perf_counter()
        vfe.rollout(sim, policy, seed=0)
        return batch / (time.perf_counter() - t0)

    def one_at_a_time() -> float:
        t0 = time.perf_counter()
        for sc in fields[:single]:
            env = vfe.parallel_env(sc, terminate_on_collision=False)
            c1 = vfe.scripted_policy("c1", env)
            obs, _ = env.reset(seed=0)
            while env.agents:
                obs, *_ = env.step(c1.act(obs))
        return single / (time.perf_counter() - t0)

    return paired(batched, one_at_a_time, repeats)


# ---- scaling ------------------------------------------------------------------------------------
def scaling_scenario(n_robots: int, n_obstacles: int):
    """N robots on a circle of 0.4 N / pi m radius round the centre of a 40 m line, M obstacles on
    and beside the line ahead (fixed, seeded draw)."""
    rng = np.random.default_rng(n_robots * 100 + n_obstacles)
    radius = 0.4 * n_robots / np.pi
    ang = 2 * np.pi * np.arange(n_robots) / n_robots
    offsets = tuple(zip((radius * np.cos(ang)).tolist(), (radius * np.sin(ang)).tolist(), strict=True))
    obstacles = tuple((float(rng.uniform(3, 38)), float(rng.uniform(-3, 3)), 0.2, 0.45) for _ in range(n_obstacles))
    return vfe.Scenario(
        name=f"scaling_n{n_robots}_m{n_obstacles}",
        path={"kind": "line", "start": [0, 0], "end": [40, 0]},
        offsets=offsets,
        obstacles=obstacles,
        path_law="P2",
    )


def scaling(batch: int, steps: int, robots, obstacles, rounds: int = 7) -> list[dict]:
    """Cost per env-step of every (N, M) cell, in ``rounds`` round-robin passes over all cells (a
    block of ``steps`` each): the machine's drift then touches every cell alike, and each cell's
    median over the passes is what it costs."""
    cells = []
    for n in robots:
        for m in obstacles:
            sim = vfe.FormationSim(scaling_scenario(n, m), n_envs=batch)
            policy = vfe.C1Policy()
            sim.reset(seed=0)
            policy.reset(sim)
            sim.step(policy.act(sim))  # compile
            cells.append((n, m, sim, policy, []))
    for _ in range(rounds):
        for _, _, sim, policy, costs in cells:
            t0 = time.perf_counter()
            for _ in range(steps):
                sim.step(policy.act(sim))
            costs.append((time.perf_counter() - t0) / (batch * steps))
    rows = []
    for n, m, _, _, costs in cells:
        rows.append({"robots": n, "obstacles": m, "us_per_env_step": float(np.median(costs)) * 1e6})
        print(f"  N={n:2d} M={m:2d}: {rows[-1]['us_per_env_step']:7.2f} us per env-step", flush=True)
    return rows


def scaling_plot(rows: list[dict], path: pathlib.Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.8), dpi=110)
    for m in sorted({r["obstacles"] for r in rows}):
        pts = sorted((r["robots"], r["us_per_env_step"]) for r in rows if r["obstacles"] == m)
        ax.plot(*zip(*pts, strict=True), marker="o", label=f"M = {m} obstacles")
    ns = np.array(sorted({r["robots"] for r in rows}), dtype=float)
    ref = [r["us_per_env_step"] for r in rows if r["robots"] == ns[0] and r["obstacles"] == 0][0]
    ax.plot(ns, ref * ns**2 / ns[0] ** 2, "k:", lw=1, label="N$^2$ from N = 2, M = 0")
    ax.set_xscale("log", base=2)
    ax.set_xticks(ns, [f"{n:g}" for n in ns])
    ax.set_yscale("log")
    ax.set_xlabel("N robots")
    ax.set_ylabel("closed-loop cost, us per env-step")
    ax.set_title(f"Simulator + C1 at B = {rows[0]['batch']} (benchmarks/run.py --scaling)", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


# ---- contention ---------------------------------------------------------------------------------
def _spin(stop) -> None:  # a busy process: what else runs on a shared machine
    while not stop.is_set():
        pass


class Busy:
    """Two busy processes for the duration of a ``with`` block."""

    def __init__(self, n: int = 2):
        self.n = n

    def __enter__(self):
        ctx = multiprocessing.get_context("spawn")
        self.stop = ctx.Event()
        self.procs = [ctx.Process(target=_spin, args=(self.stop,), daemon=True) for _ in range(self.n)]
        for p in self.procs:
            p.start()
        time.sleep(0.3)
        return self

    def __exit__(self, *exc):
        self.stop.set()
        for p in self.procs:
            p.join(5)
            if p.is_alive():
                p.kill()


def contended(batch: int, steps: int, slots: int, rollouts: int, repeats: int) -> dict:
    """Idle rate over the rate beside two busy processes, in alternating blocks (1 = unaffected)."""
    loop = closed_loop.ClosedLoop(batch)

    def under_load(block):
        def run():
            with Busy():
                return block()

        return run

    out = {}
    rollout = paired(lambda: loop.block(steps), under_load(lambda: loop.block(steps)), repeats)
    out[f"closed loop B={batch}"] = rollout
    train = lambda: ppo_throughput.rate(ppo_throughput.ours, slots, rollouts)  # noqa: E731
    out["PPO training"] = paired(train, under_load(train), repeats)
    return out


# ---- the table ----------------------------------------------------------------------------------
def _fmt(rate: float) -> str:
    return f"{rate / 1e6:.2f} M" if rate >= 1e6 else f"{rate / 1e3:.1f} k" if rate >= 1e4 else f"{rate:,.0f}"


def _flags(results: dict) -> str:
    """The flags of the run that made ``results``, as its command line had them."""
    given = [("--quick", results.get("quick")), ("--scaling", "scaling" in results)]
    given.append(("--contended", "contended" in results))
    return "".join(f" {name}" for name, on in given if on)


def render(results: dict) -> str:
    """The speed table of docs/speed.md (markdown) from a results dict."""
    m = results["machine"]
    lines = [
        f"Measured by `python benchmarks/run.py{_flags(results)}` on "
        f"{results['date']}, {m['cpus']} CPU cores ({m['platform']}), Python {m['python']}, numba {m['numba']}.",
        "",
        "| figure | ours | peer | ratio (median of paired blocks, range) |",
        "|---|---|---|---|",
    ]
    for row in results["figures"]:
        if "skipped" in row:
            lines.append(f"| {row['what']} | skipped: {row['skipped']} | | |")
            continue
        lo, hi = row["ratio_range"]
        lines.append(
            f"| {row['what']} | {_fmt(row['ours'])} {row['unit']} | {row['peer_name']}: {_fmt(row['peer'])} "
            f"| **{row['ratio']:.1f}x** ({lo:.1f}-{hi:.1f}x, {row['blocks']} pairs) |"
        )
    if results.get("contended"):
        lines += [
            "",
            "| beside two busy processes | idle / contended speed (1 = unaffected; target <= 2.5) |",
            "|---|---|",
        ]
        for name, row in results["contended"].items():
            lo, hi = row["ratio_range"]
            lines.append(f"| {name} | {row['ratio']:.2f}x ({lo:.2f}-{hi:.2f}x) |")
    if results.get("scaling"):
        rows = results["scaling"]
        ms = sorted({r["obstacles"] for r in rows})
        lines += ["", f"| us per env-step, B = {rows[0]['batch']} | " + " | ".join(f"M = {m}" for m in ms) + " |"]
        lines.append("|---" * (len(ms) + 1) + "|")
        for n in sorted({r["robots"] for r in rows}):
            cells = [
                f"{r['us_per_env_step']:.2f}" for m in ms for r in rows if r["robots"] == n and r["obstacles"] == m
            ]
            lines.append(f"| N = {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_readme(results: dict, readme: pathlib.Path = SPEED_PAGE) -> None:
    text = readme.read_text()
    if START not in text or END not in text:
        raise SystemExit(f"{readme} has no speed table markers ({START} ... {END})")
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    readme.write_text(head + START + "\n" + render(results) + END + tail)


def machine() -> dict:
    import numba

    return {
        "cpus": os.cpu_count(),
        "platform": platform.machine(),
        "python": platform.python_version(),
        "numba": numba.__version__,
        "numpy": np.__version__,
        "threading_layer": os.environ.get("NUMBA_THREADING_LAYER", "forksafe (default)"),
    }


def results_path(quick: bool, rows: list[dict]) -> pathlib.Path:
    """Where a run writes without ``--out``: the committed :data:`RESULTS` only for a full run with
    every peer measured; a ``--quick`` run, or one with a skipped row, writes :data:`SCRATCH`."""
    return SCRATCH if quick or any("skipped" in r for r in rows) else RESULTS


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--quick", action="store_true", help="shorter blocks: every figure in under 2 minutes")
    ap.add_argument("--contended", action="store_true", help="also measure beside two busy processes")
    ap.add_argument("--scaling", action="store_true", help="also measure cost over N robots x M obstacles")
    ap.add_argument("--readme", action="store_true", help="only rewrite the table of docs/speed.md from results.json")
    ap.add_argument(
        "--out",
        help=f"where to write the results (default: {RESULTS.relative_to(HERE.parent)} for a full run with "
        f"every peer; a --quick run, or one with a peer missing, writes {SCRATCH.relative_to(HERE.parent)} "
        "instead, so the committed figures are replaced only by a run of the same kind)",
    )
    args = ap.parse_args(argv)
    if args.readme:
        args.out = args.out or str(RESULTS)
        write_readme(json.loads(pathlib.Path(args.out).read_text()))
        print(f"{SPEED_PAGE.relative_to(HERE.parent)}: speed table rewritten from {args.out}")
        return 0
    import torch

    torch.set_num_threads(1)  # the training default of train.residual_ppo, on both sides of a pair
    q = args.quick
    reps = 3 if q else 7
    figures: list[tuple[str, str, str, Callable[[], dict], tuple[str, ...]]] = [
        ("simulator + C1, B = 4096 (N = 3, 3 obstacles)", "env-steps/s", "VMAS navigation",
         lambda: closed_loop_vs_vmas(4096, 10 if q else 40, reps), ("vmas",)),
        ("simulator + C1, B = 1024", "env-steps/s", "VMAS navigation",
         lambda: closed_loop_vs_vmas(1024, 20 if q else 100, reps), ("vmas",)),
        ("simulator + C1, B = 4096, against JAX", "env-steps/s", "JaxMARL MPE simple_spread, jit + scan",
         lambda: closed_loop_vs_jaxmarl(4096, 10 if q else 40, reps), ("jaxmarl",)),
        ("simulator + C1, B = 1024, against JAX", "env-steps/s", "JaxMARL MPE simple_spread, jit + scan",
         lambda: closed_loop_vs_jaxmarl(1024, 20 if q else 100, reps), ("jaxmarl",)),
        ("one ParallelEnv (N = 3, 3 obstacles)", "env-steps/s", "mpe2 simple_spread",
         lambda: parallel_env_vs_mpe2(1000 if q else 2000, 7 if q else 21), ("mpe2",)),
        ("one Gymnasium env (the same task)", "env-steps/s", "mpe2 simple_spread",
         lambda: gym_env_vs_mpe2(1000 if q else 2000, 7 if q else 21), ("mpe2",)),
        ("Gymnasium vector env, 256 sub-envs", "env-steps/s", "make_vec sync, 256 envs",
         lambda: vector_env_vs_sync(256, 20 if q else 100, reps), ()),
        ("evaluation: C1 on medium test fields, batched", "episodes/s", "one ParallelEnv at a time",
         lambda: evaluation_vs_single_env(32 if q else 100, 2 if q else 5, 2 if q else 3), ()),
        ("PPO training, 96 agent slots", "agent-steps/s", "SB3 + SuperSuit on mpe2 simple_spread",
         lambda: ppo_vs_supersuit_mpe2(96, 1 if q else 4, 2 if q else 3), ("mpe2", "supersuit")),
        ("PPO training, the same env", "agent-steps/s", "SB3 + SuperSuit on our ParallelEnv",
         lambda: ppo_vs_supersuit_same_env(96, 1 if q else 4, 2 if q else 3), ("supersuit",)),
    ]  # fmt: skip
    t_start = time.perf_counter()
    rows = []
    for what, unit, peer_name, run, needs in figures:
        missing = [n for n in needs if not _have(n)]
        if missing:
            rows.append({"what": what, "skipped": f'{", ".join(missing)} not installed (pip install -e ".[bench]")'})
            print(f"{what}: skipped ({', '.join(missing)} missing)", flush=True)
            continue
        row = {"what": what, "unit": unit, "peer_name": peer_name, **run()}
        rows.append(row)
        print(
            f"{what}: {_fmt(row['ours'])} {unit} vs {peer_name} {_fmt(row['peer'])}: {row['ratio']:.1f}x "
            f"({row['ratio_range'][0]:.1f}-{row['ratio_range'][1]:.1f}x)",
            flush=True,
        )
    results = {
        "date": datetime.date.today().isoformat(),
        "quick": q,
        "machine": machine(),
        "figures": rows,
    }
    if args.contended:
        print("beside two busy processes:", flush=True)
        results["contended"] = contended(1024, 20 if q else 60, 96, 1 if q else 2, 2 if q else 4)
        for name, row in results["contended"].items():
            print(f"  {name}: idle / contended = {row['ratio']:.2f}x", flush=True)
    if args.scaling:
        print("scaling (simulator + C1):", flush=True)
        batch = 256 if q else 1024
        grid = [
            {**r, "batch": batch}
            for r in scaling(batch, 10 if q else 30, (2, 3, 4, 8, 16), (0, 3, 10, 30), 3 if q else 7)
        ]
        results["scaling"] = grid
        if _have("matplotlib"):  # a --quick run's figure is scratch too, beside its results
            scaling_plot(grid, HERE / "scaling-scratch.png" if q else HERE.parent / "docs" / "scaling.png")
    results["seconds"] = round(time.perf_counter() - t_start, 1)
    if args.out is None:
        args.out = str(results_path(q, rows))
        if args.out != str(RESULTS):
            why = "--quick" if q else "a peer is missing"
            print(f"{why}: writing {args.out}, not the committed {RESULTS.name}", flush=True)
    write_json(args.out, results)
    print()
    print(render(results), end="")
    print(f"\n{results['seconds']:.0f} s; wrote {args.out} (docs/speed.md: python benchmarks/run.py --readme)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
