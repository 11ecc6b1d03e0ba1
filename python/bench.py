"""How much of the Rust speed naohrl keeps from Python, in one run.

For each platform `naohrl bench sim` times (flat, sine-pitch:7@0.25; nominal gait, zero
action, a new seed whenever an episode ends), this times the same stepping through
`naohrl.make` (a Gymnasium loop in Python) and through `naohrl.make_vec(2)`, interleaved
with `naohrl bench sim` itself, and prints the ratios:

- make / bench sim: control steps per second from Python over Rust's (wall, and per CPU
  second, which a machine shared with other work disturbs less);
- make_vec(2) / make: environment steps per second of two environments in two Rust
  threads over one environment's (wall; it needs two free cores to reach 2), and of the
  same two on one thread (what batching alone gives, with no second core); per CPU
  second of all threads, make_vec(2) / make shows what handing work to a second thread
  costs (1: nothing, so two free cores would give close to 2).

Each figure is the median over `--repeats` rounds. Usage (from the repository root, with
the package installed and `cargo build --release` done):

    python python/bench.py [--steps 3000] [--repeats 3] [--bin target/release/naohrl]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
# Run as a script, Python puts python/ first on the path, where naohrl/ holds the sources
# without their native module: the installed package is the one to time.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != HERE]
sys.path.insert(0, str(HERE / "tests"))
import rust_cli  # noqa: E402

import naohrl  # noqa: E402

PLATFORMS = ("flat", "sine-pitch:7@0.25")


def time_single(platform: str, steps: int) -> tuple[float, float]:
    """(control steps per wall second, per CPU second) of one env stepped from Python."""
    env = naohrl.make(platform)
    zero = np.zeros(env.action_space.shape)
    seed = 0
    env.reset(seed=seed)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(zero)
        if terminated or truncated:
            seed += 1
            env.reset(seed=seed)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    return steps / wall, steps / cpu


def time_vec(platform: str, steps: int, n: int, threads: int) -> tuple[float, float]:
    """(environment steps per wall second, per CPU second of all threads) of make_vec(n)
    (next-step autoreset)."""
    vec = naohrl.make_vec(n, platform, threads=threads)
    zero = np.zeros(vec.action_space.shape)
    vec.reset(seed=0)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        vec.step(zero)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    return n * steps / wall, n * steps / cpu


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=3000, help="control steps per timing (bench sim's)")
    p.add_argument("--repeats", type=int, default=3, help="rounds; medians are reported")
    p.add_argument(
        "--bin", type=Path, default=None, help="the naohrl binary (default: target/release/naohrl)"
    )
    p.add_argument("--json", action="store_true", help="print the figures as one JSON line too")
    args = p.parse_args()
    binary = args.bin or rust_cli.find_binary()
    if binary is None or not Path(binary).is_file():
        print("no naohrl binary: run `cargo build --release` or give --bin", file=sys.stderr)
        return 2

    rounds: dict[str, dict[str, list[float]]] = {
        pl: {
            "rust": [],
            "rust_cpu": [],
            "py": [],
            "py_cpu": [],
            "vec2": [],
            "vec2_cpu": [],
            "vec2_1t": [],
        }
        for pl in PLATFORMS
    }
    with tempfile.TemporaryDirectory() as run_dir:
        for r in range(args.repeats):
            lines = rust_cli.run(Path(binary), Path(run_dir), ["bench", "sim"])
            rust = {x["platform"]: x for x in lines[-1]["results"]}
            for pl in PLATFORMS:
                rounds[pl]["rust"].append(rust[pl]["control_steps_per_s"])
                rounds[pl]["rust_cpu"].append(rust[pl]["control_steps_per_cpu_s"] or float("nan"))
                py, py_cpu = time_single(pl, args.steps)
                rounds[pl]["py"].append(py)
                rounds[pl]["py_cpu"].append(py_cpu)
                vec2, vec2_cpu = time_vec(pl, args.steps, 2, threads=2)
                rounds[pl]["vec2"].append(vec2)
                rounds[pl]["vec2_cpu"].append(vec2_cpu)
                rounds[pl]["vec2_1t"].append(time_vec(pl, args.steps, 2, threads=1)[0])
            print(f"round {r + 1}/{args.repeats} done", file=sys.stderr)

    figures = {}
    print(f"{args.steps} control steps per timing, medians of {args.repeats} rounds")
    print(
        f"{'platform':<20} {'bench sim':>10} {'make':>8} {'ratio':>6} {'CPU ratio':>9} "
        f"{'make_vec(2)':>11} {'vs make':>7} {'CPU':>5} {'1 thread':>8} {'vs make':>7}"
    )
    for pl in PLATFORMS:
        m = {k: statistics.median(v) for k, v in rounds[pl].items()}
        f = {
            "bench_sim_steps_per_s": m["rust"],
            "make_steps_per_s": m["py"],
            "make_over_bench_sim": m["py"] / m["rust"],
            "make_over_bench_sim_cpu": m["py_cpu"] / m["rust_cpu"],
            "make_vec2_env_steps_per_s": m["vec2"],
            "make_vec2_over_make": m["vec2"] / m["py"],
            # Below 1: CPU time spent on handing work over (what two free cores lose).
            "make_vec2_over_make_cpu": m["vec2_cpu"] / m["py_cpu"],
            "make_vec2_1thread_env_steps_per_s": m["vec2_1t"],
            "make_vec2_1thread_over_make": m["vec2_1t"] / m["py"],
        }
        figures[pl] = f
        print(
            f"{pl:<20} {m['rust']:>10.0f} {m['py']:>8.0f} {f['make_over_bench_sim']:>6.2f} "
            f"{f['make_over_bench_sim_cpu']:>9.2f} {m['vec2']:>11.0f} {f['make_vec2_over_make']:>7.2f} "
            f"{f['make_vec2_over_make_cpu']:>5.2f} "
            f"{m['vec2_1t']:>8.0f} {f['make_vec2_1thread_over_make']:>7.2f}"
        )
    if args.json:
        print(json.dumps({"steps": args.steps, "repeats": args.repeats, "figures": figures}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
