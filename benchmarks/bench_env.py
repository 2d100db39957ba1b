"""Environment speed: steps/s for B=1 and B=64, surrogate and detailed backends, all transforms
on (reward, hour encoding, scaling, 24-h history, incremental action), against a bare
``env._step`` loop on the same base env (the difference is TorchRL's bookkeeping), plus the
Gymnasium adapter and the PSO water-curve fit time.

    python benchmarks/bench_env.py                     # tiny surrogate (same 2x32 LSTM, little training; in a
                                                       # temporary cache unless $TORCHDH_CACHE is set)
    python benchmarks/bench_env.py --surrogate cached  # the default config's surrogate, from the project's cache
                                                       # ($TORCHDH_CACHE or ./.cache/torchdh; fitted there if missing)
    python benchmarks/bench_env.py --pso full          # time the default PSO fit (16 x 7 seasons x 21 evals)
    python benchmarks/bench_env.py --json out.json

"TorchRL + transforms" is ``env.rollout`` (it also stacks the whole trajectory at the end);
"step loop" is what a collector runs per one-step batch (policy, ``step_and_maybe_reset``),
nothing stacked; "without the transforms" is that loop on the base env (the setpoint written
directly, no policy): TorchRL's own ``EnvBase.step`` / ``step_mdp`` cost over the bare ``_step``,
which no transform can take back. "steps/s" counts batched steps (one call advances B seasons by one hour);
"env-steps/s" = B x steps/s, the figure to compare with single-env loops. Speed does not depend on the
surrogate's weights, only on its architecture, so the tiny one measures the same thing.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

import torch
from tensordict.nn import TensorDictModuleBase

TINY_SURROGATE = [
    "dataset.n_series=6",
    "dataset.chunk_size=6",
    "surrogate.fit.max_epochs=1",
    "surrogate.fit.steps_per_epoch=5",
    "surrogate.fit.seq_len=160",
    "surrogate.fit.batch_size=8",
    "surrogate.fit.val_windows=32",
]


def _timed(fn, steps: int) -> float:
    start = time.perf_counter()
    fn()
    return steps / (time.perf_counter() - start)


class _ConstantAction(TensorDictModuleBase):
    """The cheapest possible agent (the 0 K offset), so the timing is the environment's."""

    def __init__(self, action: torch.Tensor):
        super().__init__()
        self.in_keys, self.out_keys = ["observation"], ["action"]
        self.action = action

    def forward(self, td):
        return td.set("action", self.action)


def bench_env(cfg, artifacts, backend: str, batch: int, steps: int) -> dict[str, float]:
    from torchdh.envs import SETPOINT_KEY, EnvSettings, make_env

    env = make_env(
        EnvSettings.from_config(cfg), artifacts, backend=backend, action_mode="incremental", batch_size=batch
    )
    base = env.base_env
    td = base.reset()
    td.set(SETPOINT_KEY, torch.full((batch, 1), 40.0))

    def bare():
        for _ in range(steps):
            base._step(td)

    base.reset()
    bare_sps = _timed(bare, steps)
    start_td = env.reset()  # the warm-up (inside reset) is not timed, as in the bare loop
    n_actions = env.action_spec.shape[-1]
    action = torch.nn.functional.one_hot(torch.full((batch,), n_actions // 2), n_actions).long()

    policy = _ConstantAction(action)
    full_sps = _timed(
        lambda: env.rollout(steps, policy, break_when_any_done=False, auto_reset=False, tensordict=start_td), steps
    )

    loop_td = env.reset()  # the warm-up is not timed

    def stepped():  # what a collector runs per batch of one step: policy, step, step_mdp (+ resets), no stacking
        td = loop_td
        for _ in range(steps):
            _, td = env.step_and_maybe_reset(policy(td))

    stepped_sps = _timed(stepped, steps)
    base_td = base.reset()
    setpoint = torch.full((batch, 1), 40.0)

    def base_stepped():  # the same loop on the base env, no transform: TorchRL's own per-step cost
        td = base_td
        for _ in range(steps):
            td.set(SETPOINT_KEY, setpoint)
            _, td = base.step_and_maybe_reset(td)

    base_stepped_sps = _timed(base_stepped, steps)
    return {
        "bare_steps_per_s": bare_sps,
        "torchrl_steps_per_s": full_sps,
        "step_loop_steps_per_s": stepped_sps,
        "base_step_loop_steps_per_s": base_stepped_sps,
        "bare_env_steps_per_s": bare_sps * batch,
        "torchrl_env_steps_per_s": full_sps * batch,
        "torchrl_overhead_ms_per_step": 1000 * (1 / full_sps - 1 / bare_sps),
    }


def bench_gym(overrides: list[str], steps: int) -> float:
    import gymnasium

    from torchdh.envs import GYM_ID

    env = gymnasium.make(GYM_ID, overrides=overrides)
    env.reset(seed=0)

    def run():
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(6)
            if term or trunc:
                env.reset()

    return _timed(run, steps)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=400, help="timed steps per case")
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 64])
    parser.add_argument("--surrogate", choices=["tiny", "cached"], default="tiny")
    parser.add_argument(
        "--pso",
        choices=["none", "short", "full"],
        default="short",
        help="short: 8 particles x 2 iterations on 48-h seasons; full: the default fit",
    )
    parser.add_argument("--json", default=None, help="also write the results here")
    args = parser.parse_args()
    torch.set_num_threads(1)
    scratch = None
    if args.surrogate == "tiny" and "TORCHDH_CACHE" not in os.environ:  # the tiny artifacts: built, then dropped
        scratch = tempfile.TemporaryDirectory(prefix="torchdh-bench-")
        os.environ["TORCHDH_CACHE"] = scratch.name
    # --surrogate cached: the project's cache ($TORCHDH_CACHE or ./.cache/torchdh), fitted there on first use
    from torchdh.config import compose_config

    base_over = [
        "env.water_curve=[38.0,-0.6]",
        "env.seasons.seeds_per_city=1",
        f"env.control_hours={args.steps + 8}",
    ]
    if not 1 <= args.steps <= 1800:
        parser.error("--steps must lie in 1..1800 (one season)")
    if args.surrogate == "tiny":
        base_over += TINY_SURROGATE
    cfg = compose_config(base_over)
    results: dict[str, object] = {
        "torch_threads": torch.get_num_threads(),
        "steps": args.steps,
        "surrogate": args.surrogate,
    }
    from torchdh.artifacts import prepare

    artifacts = prepare(cfg, backends=["surrogate", "physics"], progress=False).env  # the tiny or cached surrogate
    for backend in ("surrogate", "physics"):
        for batch in args.batches:
            r = bench_env(cfg, artifacts, backend, batch, args.steps)
            results[f"{backend}_B{batch}"] = r
            print(
                f"{backend:9s} B={batch:3d}: bare {r['bare_steps_per_s']:7.0f} steps/s "
                f"({r['bare_env_steps_per_s']:8.0f} env-steps/s) | TorchRL + transforms "
                f"{r['torchrl_steps_per_s']:7.0f} steps/s ({r['torchrl_env_steps_per_s']:8.0f} env-steps/s), "
                f"overhead {r['torchrl_overhead_ms_per_step']:.2f} ms/step | step loop (no stacking) "
                f"{r['step_loop_steps_per_s']:7.0f} steps/s (without the transforms "
                f"{r['base_step_loop_steps_per_s']:7.0f})",
                flush=True,
            )
    for backend in ("surrogate", "physics"):
        sps = bench_gym([*base_over, f"env.model={backend}"], args.steps)
        results[f"gym_{backend}_steps_per_s"] = sps
        print(f"gymnasium adapter ({backend}): {sps:.0f} steps/s", flush=True)
    if args.pso != "none":
        from torchdh.baselines import make_controller
        from torchdh.envs import EnvArtifacts

        over = (
            []
            if args.pso == "full"
            else [
                "env.control_hours=48",
                "baselines.water_curve.pso.n_particles=8",
                "baselines.water_curve.pso.n_iterations=2",
            ]
        )
        pcfg = compose_config([o for o in base_over if not o.startswith("env.control_hours")] + over)
        fit = make_controller(pcfg, "water_curve").fit(pcfg, EnvArtifacts(), progress=False)  # on the physics backend
        n_eval = len(fit["cost_history"])
        results["pso"] = {
            "mode": args.pso,
            "fit_seconds": fit["fit_seconds"],
            "evaluations": n_eval,
            "n_particles": int(pcfg.baselines.water_curve.pso.n_particles),
            "alpha": fit["alpha"],
            "beta": fit["beta"],
        }
        print(
            f"PSO water curve ({args.pso}): {fit['fit_seconds']:.1f} s for {n_eval} swarm evaluations "
            f"({fit['fit_seconds'] / n_eval:.2f} s each); alpha={fit['alpha']:.2f}, beta={fit['beta']:.3f}"
        )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)


if __name__ == "__main__":
    main()
