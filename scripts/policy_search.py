"""Experiment: a policy search through the Gymnasium vector environment (qcsim.gym), against the
paper's LQ (Method B) and sliding mode (Method A) on the same road.

The policy is linear state feedback on what the sensors report, u = −θ · (observation / scale),
in newtons (observation: S1 z̈1, S2 ż1, S4 z1, S3 ż2, S5 z2 and the applied force; the scale puts
each near 1). θ is found by augmented random search (Mania, Guy and Recht, 2018, "ARS V1"): each
generation evaluates θ ± σδ_k for `directions` random directions δ_k, and θ alone, as one vector
environment of 2·directions + 1 rigs stepped together, and moves θ along the best directions
weighted by their return difference. The return is the mean reward, −J (eq. 8) over the run.

Writes policy_search.csv (one line per generation), policy_search.md and policy_search.png, and
prints how close the best policy's J comes to B's and A's. No deep-learning dependency.

Only the public API. Run:  python scripts/policy_search.py --out runs/policy_search   (--quick: CI)
"""

from __future__ import annotations

import argparse
import csv
import pathlib

import numpy as np

import qcsim
import qcsim.gym

SCALE = np.array([1.0, 0.02, 0.002, 0.02, 0.002, 50.0])  # m/s², m/s, m, m/s, m, N: each of order 1
FORCE_PER_UNIT_N = 50.0
ROAD = {"kind": "random", "rms_m": 0.001, "bandwidth_hz": 5.0, "seed": 0}


def episode_returns(env, thetas, seed: int) -> np.ndarray:
    """Mean reward of each policy θ_k (one rig each) over one episode of the vector environment."""
    obs, _ = env.reset(options={"road_seed": seed})  # every rig on the same road, seed `seed`
    total, steps = np.zeros(env.num_envs), 0
    alive = np.ones(env.num_envs, dtype=bool)
    while True:
        u = -FORCE_PER_UNIT_N * np.sum(thetas * (obs / SCALE), axis=1)
        obs, reward, terminated, truncated, _ = env.step(u[:, None])
        total += reward
        steps += 1
        alive &= ~terminated
        if (terminated | truncated).all() or not alive.any() or truncated.any():
            break
    return np.where(alive, total / steps, -np.inf)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--quick", action="store_true", help="two generations of short episodes (CI)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the search directions")
    args = parser.parse_args(argv)
    out = pathlib.Path(args.out)
    generations, directions, duration = (2, 4, 3.0) if args.quick else (30, 8, 10.0)
    step_size, sigma, top = 0.05, 0.1, max(1, directions // 2)
    settings = {"run": {"duration_s": duration, "transient_s": 0.0}, "road": ROAD}
    env = qcsim.gym.QuarterCarVectorEnv(2 * directions + 1, settings, nthread=2, observation="si", action="newton")
    rng = np.random.default_rng(args.seed)
    theta = np.zeros(len(SCALE))
    history = []
    for generation in range(generations):
        deltas = rng.standard_normal((directions, len(SCALE)))
        thetas = np.vstack([theta, theta + sigma * deltas, theta - sigma * deltas])
        returns = episode_returns(env, thetas, seed=ROAD["seed"])
        history.append({"generation": generation, "J_of_theta": -returns[0],
                        **{f"theta{j}": v for j, v in enumerate(theta)}})
        plus, minus = returns[1:directions + 1], returns[directions + 1:]
        finite = np.isfinite(plus) & np.isfinite(minus)
        if not finite.any():
            sigma /= 2  # every direction diverged: look closer
            continue
        order = np.argsort(-np.maximum(plus, minus) * finite)[:top]
        order = order[finite[order]]
        spread = np.std(np.concatenate([plus[order], minus[order]])) or 1.0
        theta = theta + step_size / (len(order) * spread) * ((plus[order] - minus[order]) @ deltas[order])
    final = episode_returns(env, np.vstack([theta] * env.num_envs), seed=ROAD["seed"])[0]
    history.append({"generation": generations, "J_of_theta": -final, **{f"theta{j}": v for j, v in enumerate(theta)}})
    env.close()

    paper = {m: r.metrics["J"] for m, r in zip("ABC", qcsim.run_batch(
        [{"run": {"duration_s": duration, "transient_s": 0.0, "method": m}, "road": ROAD} for m in "ABC"],
        record=False), strict=True)}
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "policy_search.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(history[0]))
        writer.writeheader()
        writer.writerows(history)
    best = min(history, key=lambda h: h["J_of_theta"])
    lines = [f"Linear policy by random search, {generations} generations x {2 * directions + 1} rigs, "
             f"{duration:g} s episodes on the random road (seed {ROAD['seed']}). J over the whole episode (eq. 8).", "",
             "| controller | J |", "|---|---|",
             f"| best policy (generation {best['generation']}) | {best['J_of_theta']:.4g} |"]
    lines += [f"| Method {m} | {paper[m]:.4g} |" for m in "ABC"]
    (out / "policy_search.md").write_text("\n".join(lines) + "\n")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.4))
    ax.semilogy([h["generation"] for h in history], [h["J_of_theta"] for h in history], "o-", label="policy θ")
    for m, color in zip("ABC", ("#d62728", "#1f77b4", "#7f7f7f"), strict=True):
        ax.axhline(paper[m], color=color, ls="--", label=f"Method {m}")
    ax.set(xlabel="generation", ylabel="J (eq. 8)", title="random search over linear feedback")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "policy_search.png", dpi=110)
    print(f"best policy J {best['J_of_theta']:.4g} (generation {best['generation']}): "
          f"{best['J_of_theta'] / paper['B']:.2f} x B's {paper['B']:.4g}, {best['J_of_theta'] / paper['A']:.2f} x A's "
          f"{paper['A']:.4g}, {best['J_of_theta'] / paper['C']:.2f} x passive C's {paper['C']:.4g}")
    print(f"wrote {out}: policy_search.csv/.md/.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
