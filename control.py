"""Run the supervisory controller next to a substation: a thin Hydra app (README, "A real site").

    python control.py control.io=simulated control.hours=168 hydra.run.dir=DIR   # simulated substation, OPC UA
    python control.py control.io.endpoint=opc.tcp://plc:4840 control.io.nodes_file=nodes.yaml   # shadow mode
    python control.py control.io=csv control.io.path=substation.csv               # replay a measured file

Reads top to bottom: compose the config, pick the policy (the newest agent of the composed
run, or the one named), prepare the artifacts (the fitted water curve: the fallback; the PID
when it runs), open the site (its interface and clock), build the site env and the policy on it,
run the control loop, and write ``DIR/control_summary.json`` (hours, setpoints written,
fallbacks per rule, largest ramp, setpoints out of bounds, lost rows, decision latency; with
the simulated substation also the season's comfort as the plant measured it).
"""

from __future__ import annotations

from pathlib import Path

import hydra
import torch
from hydra.utils import get_original_cwd
from omegaconf import DictConfig

from torchdh.artifacts import prepare
from torchdh.config import check_config
from torchdh.deploy import (
    SupervisoryController,
    make_shield,
    make_site_env,
    make_store,
    open_site,
    resolve_policy,
    run_summary,
)
from torchdh.utils.io import atomic_write_json


@hydra.main(version_base="1.3", config_path="conf", config_name="control")
def main(cfg: DictConfig) -> None:
    check_config(cfg)  # a misspelt key or a wrong type is refused before any work
    from hydra.core.hydra_config import HydraConfig

    torch.set_num_threads(1)
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    choice = resolve_policy(cfg, root=Path(get_original_cwd()))
    simulated = str(cfg.control.io.kind) == "simulated"
    # the water curve is always prepared (the fallback); a controller other than the agent is prepared too
    baselines = ["water_curve"] + ([choice.name] if choice.name not in ("agent", "water_curve") else [])
    artifacts = prepare(cfg, backends=["physics"] if simulated else [], baselines=baselines)
    site = open_site(cfg, artifacts, out_dir)
    store = make_store(cfg.control.store)
    store.take_lease()  # one controller per store: a second is refused here, before it builds anything
    try:
        env, policy = make_site_env(cfg, artifacts, choice, site.rooms)
        controller = SupervisoryController(
            env=env,
            policy=policy,
            policy_name=choice.record_name,
            curve=artifacts.env.water_curve,
            shield=make_shield(cfg, site.rooms),
            io=site.io,
            store=store,
            clock=site.clock,
            mode=str(cfg.control.mode),
            history_hours=int(cfg.env.history.hours),
            utc_offset_hours=float(cfg.control.site.utc_offset_hours),
            season_start=site.season_start,
        )
        decisions = controller.run(site.periods(cfg.control.hours), progress=bool(cfg.control.progress))
        summary = run_summary(cfg, choice, decisions, controller, site)
    finally:
        site.close()
        store.close()
    atomic_write_json(out_dir / "control_summary.json", summary)
    print(f"{summary['hours']} periods, {summary['setpoints_written']} written, fallbacks {summary['fallbacks']}")
    print(f"wrote {out_dir / 'control_summary.json'}")


if __name__ == "__main__":
    main()
