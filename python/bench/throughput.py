"""Steps per second from Python: the vectorised environment (with and without the grid
encoding), the single environment, and a pure-Python grid world of the same map, dynamics
and automaton. Prints one line per form and the ratio of the medians.

    python python/bench/throughput.py [--case office_world] [--envs 4096] [--seconds 2] [--repeat 5]

One core: run it with the other core idle, or read the ratios, not the figures.
"""

import argparse
import statistics
import time

import numpy as np

import ltlzero


class PythonGridWorld:
    """The same world in plain Python: walls, the slip, the letter of every cell, the
    automaton's table, many copies stepped in a Python loop."""

    MOVES = ((-1, 0), (0, 1), (1, 0), (0, -1))
    PERPENDICULAR = ((3, 1), (0, 2), (3, 1), (0, 2))

    def __init__(self, case, n, seed):
        env = ltlzero.make_env(case)
        task = env.task
        _, self.rows, self.cols = task.grid_shape
        self.slip = task.slip
        self.letters, self.step_table, accepting, self.reject = task.automaton_tables()
        self.accepting = set(accepting)
        grid = env.reset(seed=0)[0]["grid"]
        self.walls = {(r, c) for r in range(self.rows) for c in range(self.cols) if grid[1, r, c] == 1.0}
        self.starts = task.valid_starts
        self.horizon = task.horizon
        self.rng = np.random.default_rng(seed)
        self.random = self.rng.random
        self.copies = [self.start() for _ in range(n)]

    def start(self):
        r, c = self.starts[int(self.rng.integers(len(self.starts)))]
        q = self.step_table[0][self.letters[r * self.cols + c]]
        return [r, c, q, self.horizon - 1]

    def step(self, actions):
        rewards = []
        for copy, a in zip(self.copies, actions):
            r, c, q, left = copy
            u = self.random()
            if u >= self.slip:
                a = self.PERPENDICULAR[a][0 if u < self.slip + (1 - self.slip) / 2 else 1]
            dr, dc = self.MOVES[a]
            nr, nc = r + dr, c + dc
            if 0 <= nr < self.rows and 0 <= nc < self.cols and (nr, nc) not in self.walls:
                r, c = nr, nc
            q = self.step_table[q][self.letters[r * self.cols + c]]
            left -= 1
            if q in self.accepting or q == self.reject or left == 0:
                rewards.append(1.0 if q in self.accepting else 0.0)
                copy[:] = self.start()
            else:
                rewards.append(0.0)
                copy[:] = [r, c, q, left]
        return rewards


def rate(step, batch, seconds):
    """Product steps a second of `step()`, which advances `batch` copies."""
    steps, began = 0, time.perf_counter()
    while time.perf_counter() - began < seconds:
        step()
        steps += batch
    return steps / (time.perf_counter() - began)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--case", default="office_world")
    parser.add_argument("--envs", type=int, default=4096)
    parser.add_argument("--seconds", type=float, default=2.0)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    forms = {}

    def vector(grids, n=args.envs):
        envs = ltlzero.make_vec(args.case, n, grids=grids)
        envs.reset(seed=0)
        actions = [rng.integers(0, 4, n) for _ in range(16)]
        i = iter(range(1 << 62))
        return lambda: envs.step(actions[next(i) % 16]), n

    def single():
        env = ltlzero.make_env(args.case)
        env.reset(seed=0)

        def step():
            _, _, terminated, truncated, _ = env.step(int(rng.integers(4)))
            if terminated or truncated:
                env.reset()

        return step, 1

    def python_world():
        world = PythonGridWorld(args.case, args.envs, 0)
        actions = [list(rng.integers(0, 4, args.envs)) for _ in range(16)]
        i = iter(range(1 << 62))
        return lambda: world.step(actions[next(i) % 16]), args.envs

    makers = {
        "vector env, no grids": lambda: vector(False),
        "vector env, with grids": lambda: vector(True),
        "the same, 64 copies": lambda: vector(True, 64),
        "single env": single,
        "pure-Python grid world": python_world,
    }
    for name, make in makers.items():
        step, batch = make()
        forms[name] = [rate(step, batch, args.seconds) for _ in range(args.repeat)]
    print(f"{args.case}, {args.envs} copies, {args.repeat} rounds of {args.seconds} s (median, min–max):")
    for name, rates in forms.items():
        print(f"  {name:<24} {statistics.median(rates):>12,.0f} steps/s  ({min(rates):,.0f}–{max(rates):,.0f})")
    base = statistics.median(forms["pure-Python grid world"])
    # The pure-Python world computes no grids: only the form without them is its like.
    print(f"  vector env, no grids ÷ pure Python: {statistics.median(forms['vector env, no grids']) / base:.1f}×")


if __name__ == "__main__":
    main()
