"""The supervisory controller on a whole test season of the simulated substation, clean and under faults.

    python experiments/control_faults.py control.policy.checkpoint=RUN/agent.pt hydra.run.dir=DIR

A Hydra app over ``conf/control.yaml`` (``control.io=simulated`` is implied). It runs, on the
evaluation's first test season (``evaluation.city``, ``evaluation.seed``), on the detailed building:

1. the offline evaluation of the agent (``torchdh.evaluation.run_evaluation``, one season);
2. the same season through the OPC UA loop, clean: the supply temperatures and the MAE must
   equal the offline ones;
3. the season again under the scripted faults below (sensor dropouts, Bad status, NaN, stale
   timestamps, +80 K spikes, a stuck sensor, the server restarting, the controller killed twice
   and restarted, the policy raising), with the reaction of the shield to each.

Writes ``DIR/control_faults.json`` and ``DIR/control_faults.md`` (docs/results.md quotes it).
"""

from __future__ import annotations

import time
from pathlib import Path

import hydra
import torch
from omegaconf import DictConfig, OmegaConf

from torchdh.agents import load_policy, saved_action_mode
from torchdh.artifacts import prepare
from torchdh.config import check_config
from torchdh.deploy import resolve_policy
from torchdh.deploy.faults import check_decisions, run_scenario
from torchdh.deploy.substation import Fault
from torchdh.evaluation import AgentSpec, EvaluationSettings, run_evaluation
from torchdh.utils.io import atomic_write_json, atomic_write_text


def scripted_faults(start: int) -> tuple[list[Fault], dict[int, str], set[int], dict[int, str]]:
    """The fault script from season hour ``start`` (the first controlled hour), with the rule each should fire."""
    h = start
    faults = [
        Fault("dropout", h + 24, 3, ("outdoor_temp",)),
        Fault("bad", h + 100, 2, ("supply_temp",)),
        Fault("nan", h + 200, 6, ("indoor_temp_1S", "indoor_temp_2E", "indoor_temp_6W")),
        Fault("stale", h + 300, 2, ("return_temp",), 3.0),
        Fault("spike", h + 400, 1, ("indoor_temp_3E",), 80.0),
        Fault("spike", h + 450, 1, ("outdoor_temp",), 80.0),
        Fault("stuck", h + 500, 12, ("outdoor_temp",)),
        Fault("server_down", h + 700, 3),
        Fault("dropout", h + 900, 2, ("indoor_temp_*",)),
        Fault("stuck", h + 1100, 8, ("indoor_temp_5E",)),
    ]
    kills = {h + 800: "before_record", h + 1000: "before_write"}
    policy_errors = {h + 1200, h + 1201, h + 1202}
    expect = {
        h + 24: "measurement",
        h + 100: "measurement",
        h + 200: "indoor_imputed",
        h + 300: "measurement",
        h + 400: "indoor_imputed",
        h + 450: "measurement",
        h + 503: "measurement",  # stuck from h+500: the 4th equal value (control.shield.frozen.periods)
        h + 700: "io",
        h + 900: "indoor_sensors",
        h + 1103: "indoor_imputed",
        h + 1200: "policy_error",
    }
    return faults, kills, policy_errors, expect


@hydra.main(version_base="1.3", config_path="../conf", config_name="control")
def main(cfg: DictConfig) -> None:
    check_config(cfg)  # a misspelt key or a wrong type is refused before any work
    from hydra.core.hydra_config import HydraConfig
    from hydra.utils import get_original_cwd

    torch.set_num_threads(1)
    out = Path(HydraConfig.get().runtime.output_dir)
    cfg = OmegaConf.merge(cfg, {"evaluation": {"num_seasons": 1}, "policies": ["water_curve"]})
    if str(cfg.control.io.kind) != "simulated":
        raise ValueError("run with control.io=simulated (the default of this experiment's command line)")
    choice = resolve_policy(cfg, root=Path(get_original_cwd()))
    if choice.name != "agent":
        raise ValueError(f"this experiment compares an agent with its offline evaluation; {choice.note}")
    artifacts = prepare(cfg, backends=["physics"], baselines=["water_curve"])
    spec = AgentSpec(saved_action_mode(choice.checkpoint), lambda env: load_policy(choice.checkpoint, env=env))
    t0 = time.perf_counter()
    offline = run_evaluation(
        EvaluationSettings.from_config(cfg), artifacts, extra={"agent": spec}, out_dir=out / "offline"
    )
    offline_seconds = time.perf_counter() - t0
    series = torch.load(out / "offline" / "rollouts" / "agent-physics.pt")
    t0 = time.perf_counter()
    clean = run_scenario(cfg, artifacts, choice, out / "clean.sqlite", progress=True)
    clean_seconds = time.perf_counter() - t0
    supply = clean.rollout["next"]["supply_temp"][0, :, 0]
    start = int(cfg.env.warmup_hours)
    faults, kills, policy_errors, expect = scripted_faults(start)
    t0 = time.perf_counter()
    faulted = run_scenario(
        cfg,
        artifacts,
        choice,
        out / "faults.sqlite",
        faults=faults,
        kills=kills,
        policy_errors=policy_errors,
        progress=True,
    )
    fault_seconds = time.perf_counter() - t0
    by_hour = {d.observation["season_hour"]: d for d in faulted.decisions}
    reactions = {}
    for hour, rule in expect.items():
        fired = {r["rule"] for r in by_hour[hour].rules}
        reactions[str(hour)] = {"expected": rule, "fired": sorted(fired), "ok": rule in fired}
    for hour, point in kills.items():
        d = by_hour[hour]
        reactions[str(hour)] = {"expected": f"killed {point}, restarted", "written": bool(d.written), "ok": d.written}
    result = {
        "agent": str(choice.checkpoint),
        "season": {"city": str(cfg.evaluation.city), "seed": int(cfg.evaluation.seed)},
        "offline": {"mae": offline["policies"]["agent"]["physics"]["mae"], "seconds": round(offline_seconds, 1)},
        "clean": {
            "mae": clean.mae,
            "hours_compared": int(supply.numel()),
            "max_abs_supply_diff_k": float((supply - series["supply_temp"]).abs().max()),
            "identical_supply": bool(torch.equal(supply, series["supply_temp"])),
            "seconds": round(clean_seconds, 1),
            "summary": clean.summary,
            "checks": check_decisions(clean.decisions, cfg),
            "plant_local_curve_hours": int(clean.rollout["local_curve"].sum()),
        },
        "faults": {
            "mae": faulted.mae,
            "restarts": faulted.restarts,
            "seconds": round(fault_seconds, 1),
            "summary": faulted.summary,
            "checks": check_decisions(faulted.decisions, cfg),
            "reactions": reactions,
            "plant_local_curve_hours": int(faulted.rollout["local_curve"].sum()),
            "script": [f.__dict__ | {"signals": list(f.signals)} for f in faults],
            "kills": {str(k): v for k, v in kills.items()},
            "policy_errors": sorted(policy_errors),
        },
    }
    atomic_write_json(out / "control_faults.json", result)
    c, f = result["clean"], result["faults"]
    lines = [
        f"Agent {choice.checkpoint}, {cfg.evaluation.city} season seed {cfg.evaluation.seed}, detailed building.",
        "",
        "| run | MAE (C) | decisions | written | fallbacks (periods per rule) | max ramp (K/h) | out of bounds | "
        "lost / doubled rows | latency median / max (ms) |",
        "|---|---|---|---|---|---|---|---|---|",
        f"| offline evaluation | {result['offline']['mae']:.4f} | | | | | | | |",
    ]
    for name, r in (("OPC UA loop, clean", c), ("OPC UA loop, faults", f)):
        s = r["summary"]
        lines.append(
            f"| {name} | {r['mae']:.4f} | {s['decisions']} | {s['setpoints_written']} | {s['fallbacks']} | "
            f"{s['max_ramp_k_per_h']:.2f} | {r['checks']['out_of_bounds']} | {r['checks']['lost_rows']} / "
            f"{r['checks']['duplicated_rows']} | {s['decision_latency_ms']['median']:.1f} / "
            f"{s['decision_latency_ms']['max']:.1f} |"
        )
    lines += [
        "",
        f"Clean loop vs offline: {c['hours_compared']} controlled hours, supply temperatures identical: "
        f"{c['identical_supply']} (max |diff| {c['max_abs_supply_diff_k']:.2e} K).",
        "",
        "| season hour | fault | expected rule | fired | ok |",
        "|---|---|---|---|---|",
    ]
    for hour, r in sorted(reactions.items(), key=lambda kv: int(kv[0])):
        lines.append(f"| {hour} | | {r['expected']} | {', '.join(r.get('fired', [])) or '-'} | {r['ok']} |")
    atomic_write_text(out / "control_faults.md", "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
