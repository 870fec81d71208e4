"""Tabular Q-learning through Gymnasium on an LTLZero case, scored exactly beside the optimum
(and beside a run of ours, if given one).

    python python/examples/tabular_q.py office_world --slip 0.8 --horizon 60 --episodes 20000
    learner train cases/office_world.toml --slip 0.8 --horizon 60 --out runs/office
    python python/examples/tabular_q.py office_world --slip 0.8 --horizon 60 --ours runs/office
"""

import argparse

import numpy as np

import ltlzero


def q_learning(env, episodes, seed, alpha=0.2, gamma=0.99):
    """A move per product state (the observation's `state`), ε-greedy with ε falling to 0.05."""
    rng = np.random.default_rng(seed)
    q = np.zeros((env.observation_space["state"].n, 4))
    for episode in range(episodes):
        obs, _ = env.reset(seed=int(rng.integers(2**31)))
        epsilon = max(0.05, 1.0 - episode / (0.6 * episodes))
        done = False
        while not done:
            s = obs["state"]
            a = int(rng.integers(4)) if rng.random() < epsilon else int(np.argmax(q[s]))
            obs, reward, terminated, truncated, _ = env.step(a)
            target = reward if terminated else reward + gamma * np.max(q[obs["state"]])
            q[s, a] += alpha * (target - q[s, a])
            done = terminated or truncated
    return np.argmax(q, axis=1)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("case", help="a shipped case's name, or a case file")
    parser.add_argument("--slip", type=float)
    parser.add_argument("--horizon", type=int)
    parser.add_argument("--episodes", type=int, default=20000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--ours", help="a run directory of `learner train` on the same case, slip and horizon")
    args = parser.parse_args()

    env = ltlzero.make_env(args.case, slip=args.slip, horizon=args.horizon)
    table = q_learning(env, args.episodes, args.seed)
    scored = ltlzero.evaluate(table, args.case, slip=args.slip, horizon=args.horizon, sampled=2000)
    low, high = scored["interval"]
    print(f"{args.case}: p = {env.task.slip}, T = {env.task.horizon}, {scored['valid_starts']} valid starts")
    rows = [("optimum", f"{100 * scored['optimum']:6.2f}%"),
            (f"Q-learning, {args.episodes} episodes",
             f"{100 * scored['exact']:6.2f}% exact (ratio {scored['ratio']:.3f}); {100 * scored['sampled']:.1f}% "
             f"of {scored['runs']} rollouts, 95% interval [{100 * low:.1f}, {100 * high:.1f}]")]
    if args.ours:
        ours = ltlzero.evaluate(ltlzero.load_run(args.ours), horizon=env.task.horizon)
        rows.append((f"ours ({args.ours})", f"{100 * ours['exact']:6.2f}% exact (ratio {ours['ratio']:.3f})"))
    width = max(len(label) for label, _ in rows)
    for label, figure in rows:
        print(f"  {label:<{width}}  {figure}")


if __name__ == "__main__":
    main()
