"""Train a PPO policy (stable-baselines3) on the rig and compare it with Methods B and A on the
paper's two roads, by body-acceleration RMS, through qcsim's own evaluation path.

    pip install -e ".[rl]"                 # stable-baselines3 and torch (CPU: torch==2.13.0)
    python scripts/train_ppo.py --steps 200000
    python scripts/train_ppo.py --quick    # a few thousand steps, a shorter evaluation: a smoke run

Training: PPO (MlpPolicy) on `qcsim.gym.sb3_vec_env` (the batch vector environment, one MuJoCo
rollout call a step), in the environment's default forms (scaled float32 observations, actions in
[−1, 1] times the force bound) with its default reward, −(the integrand of J, eq. 8), normalised
by VecNormalize (rewards only); each episode a new random road (the paper's 5 Hz band-limited
road at the reproduction's calibrated amplitude) drawn from the environment's generator (--seed).

Evaluation: the roads of `qcsim reproduce` (each road's amplitude calibrated as the reproduction
calibrates it, its window 25 s with the first 5 s dropped), Methods A and B run by `qcsim.run`
with those settings (the numbers of Tables 1-2, bit for bit), and the policy run by `qcsim.run`
as a controller (`qcsim.gym.PolicyController`, deterministic actions): the same loop, delay and
metrics (`metrics["rms"]["acc_z1"]`, m/s²). Prints a table and one JSON line; writes nothing.
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
import time

QUICK_STEPS = 2048
QUICK_WINDOW = (1.0, 4.0)  # --quick evaluates on 4 s runs, 1 s dropped: not Tables 1-2's numbers
PAPER_WINDOW = (5.0, 25.0)  # `qcsim reproduce`'s transient and duration, s
TRAIN_DURATION_S = 10.0  # each training episode: 1000 control periods


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=200_000, help="PPO's total environment steps (default 200000)")
    p.add_argument("--quick", action="store_true", help=f"{QUICK_STEPS} steps and 4 s evaluation runs (< 30 s)")
    p.add_argument("--n-envs", type=int, default=8, help="rigs in the vector environment (default 8)")
    p.add_argument("--seed", type=int, default=0, help="the environments' and PPO's seed (default 0)")
    p.add_argument("--max-cpu-seconds", type=float, default=None,
                   help="stop training once this process has used this many CPU seconds, whatever --steps says "
                        "(on a shared machine a budget of one core's time, not of the wall clock)")
    p.add_argument("--max-wall-seconds", type=float, default=None,
                   help="stop training after this many seconds of the wall clock, whatever else says")
    p.add_argument("--nthread", type=int, default=1, help="MuJoCo threads of the vector environment (default 1)")
    return p


def _time_limit(seconds: float | None, wall_seconds: float | None = None):
    """A stable-baselines3 callback that ends training once the process has used `seconds` of CPU
    time since training started, or `wall_seconds` have passed (None: no such limit)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class TimeLimit(BaseCallback):
        def _on_training_start(self) -> None:
            self.start, self.wall_start = time.process_time(), time.perf_counter()

        def _on_step(self) -> bool:
            return ((seconds is None or time.process_time() - self.start < seconds)
                    and (wall_seconds is None or time.perf_counter() - self.wall_start < wall_seconds))

    return TimeLimit()


def paper_roads(window: tuple[float, float]) -> dict:
    """Each of the paper's roads ({name: road table}) at the amplitude `qcsim reproduce` calibrates
    for the run window (transient, duration): its own calibration code."""
    from qcsim.studies.reproduce.run import _calibrate_roads

    _, roads = _calibrate_roads({"transient_s": window[0], "duration_s": window[1]})
    return roads


def evaluate(policy, roads: dict, window: tuple[float, float]) -> dict:
    """{road: {"A", "B", "PPO": body-acceleration RMS, m/s²}}: every run by qcsim.run on the road's settings."""
    import qcsim
    from qcsim.gym import PolicyController

    out = {}
    for name, road in roads.items():
        run = {"transient_s": window[0], "duration_s": window[1]}
        row = {m: qcsim.run({"run": {**run, "method": m}, "road": road}).metrics["rms"]["acc_z1"] for m in "AB"}
        result = qcsim.run({"run": run, "road": road}, controller=functools.partial(PolicyController, policy=policy))
        row["PPO"] = None if result.metrics["diverged"] else result.metrics["rms"]["acc_z1"]
        out[name] = row
    return out


def main(argv: list[str] | None = None) -> dict:
    args = _parser().parse_args(argv)
    try:
        from stable_baselines3 import PPO
        from stable_baselines3.common.vec_env import VecNormalize
    except ImportError:
        sys.exit("train_ppo.py needs stable-baselines3 and torch: pip install -e '.[rl]'")
    import qcsim.gym

    import torch

    torch.set_num_threads(1)  # one core: the rigs' rollout and the network take turns
    steps = QUICK_STEPS if args.quick else args.steps
    window = QUICK_WINDOW if args.quick else PAPER_WINDOW
    t0 = time.perf_counter()
    roads = paper_roads(window)
    t_roads = time.perf_counter() - t0
    train_duration = min(TRAIN_DURATION_S, window[1])
    settings = {"run": {"duration_s": train_duration, "transient_s": 0.0}, "road": roads["random"]}
    venv = VecNormalize(qcsim.gym.sb3_vec_env(args.n_envs, settings, nthread=args.nthread),
                        norm_obs=False, norm_reward=True)
    venv.seed(args.seed)
    n_steps = 256 if args.quick else 1024  # per rig, per update
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=256, learning_rate=3e-4, gamma=0.99,
                seed=args.seed, device="cpu", verbose=0)
    t1, cpu1 = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=steps, callback=_time_limit(args.max_cpu_seconds, args.max_wall_seconds))
    t_train, cpu_train = time.perf_counter() - t1, time.process_time() - cpu1

    def policy(obs):
        return model.predict(obs, deterministic=True)[0]

    t2 = time.perf_counter()
    table = evaluate(policy, roads, window)
    t_eval = time.perf_counter() - t2
    seconds = {"roads": round(t_roads, 1), "train": round(t_train, 1), "train_cpu": round(cpu_train, 1),
               "evaluate": round(t_eval, 1)}
    summary = {"steps": int(model.num_timesteps), "n_envs": args.n_envs, "seed": args.seed, "quick": args.quick,
               "window_s": list(window), "train_episode_s": train_duration, "seconds": seconds,
               "acc_z1_rms_m_per_s2": table}
    print(f"PPO: {summary['steps']} steps in {t_train:.1f} s ({cpu_train:.1f} s of CPU; {args.n_envs} rigs); "
          f"window {window[0]:g}-{window[1]:g} s"
          + (" (--quick: not the tables' window)" if args.quick else ""))
    print("body-acceleration RMS, m/s²:   A        B        PPO")
    for name, row in table.items():
        ppo = "diverged" if row["PPO"] is None else f"{row['PPO']:.4g}"
        print(f"  {name:<8}                  {row['A']:<8.4g} {row['B']:<8.4g} {ppo}")
    print(json.dumps(summary))
    venv.close()
    return summary


if __name__ == "__main__":
    main()
