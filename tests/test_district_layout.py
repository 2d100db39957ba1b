"""The district network's layout: DESTEST-layout CSVs, inline YAML, the seeded generator, supply delays."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

from torchdh.config import CONF_DIR
from torchdh.district.layout import (
    PIPE_SERIES,
    NetworkLayout,
    Substation,
    generate_radial,
    layout_from_config,
    read_destest_csv,
    supply_delay_hours,
)

DATA = Path(__file__).parent / "data" / "district"
PIPES, NODES = DATA / "destest_pipes.csv", DATA / "destest_nodes.csv"
SUB = {"building": "multi_apartment", "scale": "from_peak_power", "building_design_kw": 10.0}


def flow_per_scale(subs: tuple[Substation, ...]) -> torch.Tensor:
    """The tests' design flow: 0.5 kg/s per building copy (not the network model's sizing)."""
    return torch.tensor([s.scale * 0.5 for s in subs], dtype=torch.float64)


def edges(layout: NetworkLayout) -> list[tuple[str, str]]:
    return [(layout.nodes[a], layout.nodes[b]) for a, b in zip(layout.pipe_from.tolist(), layout.pipe_to.tolist())]


# ---------------------------------------------------------------- DESTEST CSV


def test_the_csv_reader_orients_sorts_and_reads_every_column() -> None:
    net = read_destest_csv(PIPES, NODES, plant_node="Plant", substation=SUB)
    assert net.name == "destest_pipes" and net.n_pipes == 8 and net.nodes[0] == "Plant"
    # re-oriented away from the plant (SubA, SubC, J3 were listed towards it) and sorted by depth, ties in file order
    assert edges(net) == [
        ("Plant", "J1"),
        ("J1", "SubA"),
        ("J1", "J2"),
        ("J2", "SubB"),
        ("J2", "SubC"),
        ("J2", "J3"),
        ("J3", "SubD"),
        ("J3", "SubE"),
    ]
    assert net.depth.tolist() == [1, 2, 2, 3, 3, 3, 4, 4]
    assert net.length.tolist() == [40.0, 20.0, 40.0, 20.0, 40.0, 30.0, 20.0, 25.0]
    assert net.u_value.tolist() == [0.30, 0.19, 0.26, 0.19, 0.22, 0.22, 0.17, 0.19]
    assert net.diameter[0].item() == 0.0825 and net.diameter.dtype == torch.float64
    # substations: the nodes with peak power > 0 except the plant; scale = peak / 10 kW
    assert [s.node for s in net.substations] == ["SubA", "SubB", "SubC", "SubD", "SubE"]
    assert [s.scale for s in net.substations] == [2.0, 2.5, 3.0, 1.5, 3.0]
    assert {s.building for s in net.substations} == {"multi_apartment"}
    assert net.x[net.node_index("SubE")].item() == 105.0 and net.y[net.node_index("SubB")].item() == -20.0
    # the path of SubD: Plant->J1, J1->J2, J2->J3, J3->SubD
    assert net.path[3].nonzero().flatten().tolist() == [0, 2, 5, 6]
    assert net.feed_pipe[net.node_index("J3")].item() == 5 and net.feed_pipe[0].item() == -1


def test_without_a_nodes_file_the_leaves_are_the_substations_sized_from_their_pipe() -> None:
    net = read_destest_csv(PIPES, plant_node="Plant", substation=SUB, name="no nodes")
    assert net.name == "no nodes"
    assert sorted(s.node for s in net.substations) == ["SubA", "SubB", "SubC", "SubD", "SubE"]
    assert {s.node: s.scale for s in net.substations}["SubE"] == 3.0  # Peak Load [kW] of J3 -> SubE / 10
    assert torch.isfinite(net.x).all() and net.x[net.node_index("SubD")].item() == 130.0  # 40+40+30+20 m


def _edit(tmp_path: Path, source: Path, old: str | None = None, new: str = "", name: str | None = None) -> Path:
    """A copy of ``source`` with ``old`` replaced by ``new`` (or ``new`` appended as a line)."""
    text = source.read_text()
    if old is None:
        text = text + new + "\n"
    else:
        assert old in text
        text = text.replace(old, new)
    out = tmp_path / (name or source.name)
    out.write_text(text)
    return out


@pytest.mark.parametrize(
    "old, new, message",
    [
        (
            None,
            "SubD,SubE,10.0,0.03,0.03,5.0,80.0,0.17,",
            r"destest_pipes\.csv line 10: pipe SubD -> SubE: closes a loop",
        ),
        # J3 fed twice: both rows named, the one found second (line 7: J3 -> J2) and the first (line 10)
        (
            None,
            "J1,J3,10.0,0.03,0.03,5.0,80.0,0.17,",
            r"line 7: pipe J3 -> J2: closes a loop: .*\(.*line 10: pipe J1 -> J3\)",
        ),
        ("J2,SubB,20.0", "J2,SubX,20.0", r"line 5: pipe J2 -> SubX: node 'SubX' is not in destest_nodes\.csv"),
        ("SubC,J2,40.0", "SubC,J2,0.0", r"line 6: pipe SubC -> J2: Length \[m\] must be > 0, got 0\.0"),
        (
            "J3,SubD,20.0,0.0360",
            "J3,SubD,20.0,0.0",
            r"line 8: pipe J3 -> SubD: Inner Diameter \[m\] must be > 0, got 0\.0",
        ),
        ("80.0,0.17", "80.0,-0.17", r"line 8: pipe J3 -> SubD: U-value \[W/mK\] must be >= 0, got -0\.17"),
        ("J1,J2,40.0", "J1,J2,forty", r"line 4: pipe J1 -> J2: Length \[m\] must be a number, got 'forty'"),
        ("J3,J2,30.0", "J3,J3,30.0", r"line 7: pipe J3 -> J3: a pipe from a node to itself"),
    ],
)
def test_a_bad_pipes_csv_is_refused_naming_its_line(tmp_path: Path, old: str | None, new: str, message: str) -> None:
    bad = _edit(tmp_path, PIPES, old, new)
    with pytest.raises(ValueError, match=message):
        read_destest_csv(bad, NODES, plant_node="Plant", substation=SUB)


@pytest.mark.parametrize(
    "old, new, message",
    [
        ("SubE,105.0", "SubD,105.0", r"destest_nodes\.csv line 10: node SubD: duplicated node \(first on line 9\)"),
        (None, "Lonely,0.0,90.0,12.0,0", r"destest_nodes\.csv line 11: node Lonely: node 'Lonely' is not connected to"),
        ("SubB,80.0,-20.0,25.0", "SubB,80.0,-20.0,-25.0", r"line 6: node SubB: Peak power \[kW\] must be >= 0"),
    ],
)
def test_a_bad_nodes_csv_is_refused_naming_its_line(tmp_path: Path, old: str | None, new: str, message: str) -> None:
    bad = _edit(tmp_path, NODES, old, new)
    with pytest.raises(ValueError, match=message):
        read_destest_csv(PIPES, bad, plant_node="Plant", substation=SUB)


def test_an_island_of_pipes_is_refused_naming_a_pipe_of_it(tmp_path: Path) -> None:
    bad = _edit(tmp_path, PIPES, None, "X1,X2,10.0,0.03,0.03,5.0,80.0,0.17,")
    with pytest.raises(ValueError, match=r"line 10: pipe X1 -> X2: node 'X1' is not connected to the plant Plant"):
        read_destest_csv(bad, plant_node="Plant", substation=SUB)


def test_a_missing_column_an_unknown_plant_and_bad_substation_fields_are_refused(tmp_path: Path) -> None:
    bad = _edit(tmp_path, PIPES, "Inner Diameter [m]", "Diameter [m]")
    with pytest.raises(ValueError, match=r"destest_pipes\.csv line 1: no column 'Inner Diameter \[m\]'"):
        read_destest_csv(bad, NODES, plant_node="Plant", substation=SUB)
    with pytest.raises(ValueError, match=r"plant node 'Station' is not a node"):
        read_destest_csv(PIPES, NODES, plant_node="Station", substation=SUB)
    with pytest.raises(ValueError, match=r"substation must give at least building"):
        read_destest_csv(PIPES, NODES, plant_node="Plant", substation={"scale": 1.0})
    with pytest.raises(ValueError, match=r"destest_nodes\.csv line 4: node SubA: .*'no_such_block' has no config"):
        read_destest_csv(PIPES, NODES, plant_node="Plant", substation={**SUB, "building": "no_such_block"})
    with pytest.raises(ValueError, match=r"line 4: node SubA: .*emitter must be one of"):
        read_destest_csv(PIPES, NODES, plant_node="Plant", substation={**SUB, "emitter": "fan_coil"})
    with pytest.raises(ValueError, match=r"line 4: node SubA: scale: from_peak_power needs building_design_kw"):
        read_destest_csv(
            PIPES, NODES, plant_node="Plant", substation={"building": "multi_apartment", "scale": "from_peak_power"}
        )


# ---------------------------------------------------------------- inline YAML and substation ranges


def _small() -> dict:
    return OmegaConf.to_container(OmegaConf.load(CONF_DIR / "network" / "small.yaml"))["layout"]


def test_the_small_inline_network_loads() -> None:
    net = layout_from_config(_small())
    assert net.name == "small" and net.nodes == ("plant", "J1", "S1", "S2", "S3") and net.n_pipes == 4
    assert edges(net)[0] == ("plant", "J1") and net.depth.tolist() == [1, 2, 2, 2]
    dn65, dn32 = (next(z for z in PIPE_SERIES if z.dn == d) for d in (65, 32))
    assert net.diameter.tolist() == [dn65.inner_diameter, dn32.inner_diameter, 0.0419, dn32.inner_diameter]
    assert net.u_value[2].item() == 0.20 and net.u_value[0].item() == dn65.u_value
    s1, s2, s3 = net.substations
    assert (s1.scale, s1.emitter, s1.envelope) == (1.0, "radiator", 1.0)
    assert (s2.scale, s2.envelope) == (1.5, 1.3)
    assert (s3.emitter, s3.orientation, s3.scale) == ("floor", 90.0, 1.0)


@pytest.mark.parametrize(
    "edit, message",
    [
        (
            lambda c: c["nodes"].append({"name": "J1"}),
            r"layout\.nodes\[5\]: node J1: duplicated node \(first at nodes\[1\]\)",
        ),
        (
            lambda c: c["pipes"].append({"from": "S1", "to": "S2", "dn": 25, "length": 5.0}),
            r"layout\.pipes\[4\]: pipe S1 -> S2: closes a loop",
        ),
        (
            lambda c: c["pipes"][1].update(to="S9"),
            r"layout\.pipes\[1\]: pipe J1 -> S9: node 'S9' is not in layout\.nodes",
        ),
        (
            lambda c: c["pipes"][2].update(diameter=0.0),
            r"layout\.pipes\[2\]: pipe J1 -> S2: diameter must be > 0, got 0\.0",
        ),
        (
            lambda c: c["pipes"][3].update(length=-3.0),
            r"layout\.pipes\[3\]: pipe J1 -> S3: length must be > 0, got -3\.0",
        ),
        (lambda c: c["pipes"][2].update(u_value=-0.1), r"layout\.pipes\[2\]: pipe J1 -> S2: u_value must be >= 0"),
        (lambda c: c["pipes"][0].update(dn=70), r"layout\.pipes\[0\]: pipe plant -> J1: no DN 70 in the pipe series"),
        (
            lambda c: c["nodes"].append({"name": "X"}),
            r"layout\.nodes\[5\]: node X: node 'X' is not connected to the plant",
        ),
        (lambda c: c["substation"].pop("building"), r"layout\.nodes\[2\]: node S1: substation on S1 has no building"),
        (
            lambda c: c.update(substation={**c["substation"], "building": "tower"}),
            r"nodes\[2\]: node S1: .*'tower' has no config",
        ),
        (lambda c: c["nodes"][4]["substation"].update(emitter="fan"), r"nodes\[4\]: node S3: emitter must be one of"),
        (lambda c: c["nodes"][3]["substation"].update(scale=0.0), r"nodes\[3\]: node S2: scale must be > 0"),
        (lambda c: c["nodes"][3]["substation"].update(envelope=-1.0), r"nodes\[3\]: node S2: envelope must be > 0"),
        (
            lambda c: c["nodes"][3]["substation"].update(orientation=45),
            r"nodes\[3\]: node S2: orientation must be one of",
        ),
        (
            lambda c: c["nodes"][3]["substation"].update(radiator_exponent=2.0),
            r"nodes\[3\]: node S2: radiator_exponent must be in \[1\.0, 1\.6\]",
        ),
        (lambda c: c["nodes"][3]["substation"].update(oversize=0.3), r"nodes\[3\]: node S2: oversize must be >= 0\.5"),
        (lambda c: c["nodes"][3]["substation"].update(colour="red"), r"nodes\[3\]: node S2: unknown substation field"),
        (
            lambda c: c["nodes"][0].update(substation=True),
            r"nodes\[0\]: node plant: the plant node cannot carry a substation",
        ),
        (lambda c: c["pipes"][0].update(lenght=5.0), r"layout\.pipes\[0\]: unknown key\(s\) \['lenght'\]"),
    ],
)
def test_a_bad_inline_network_is_refused_naming_its_entry(edit, message: str) -> None:
    cfg = _small()
    edit(cfg)
    with pytest.raises(ValueError, match=message):
        layout_from_config(cfg)


def test_a_csv_source_resolves_paths_against_the_project_root() -> None:
    cfg = {
        "source": "csv",
        "name": "destest-like",
        "pipes": "tests/data/district/destest_pipes.csv",
        "nodes": str(NODES.resolve()),  # absolute
        "plant": "Plant",
        "substation": SUB,
    }
    net = layout_from_config(cfg)
    assert net.name == "destest-like" and net.n_substations == 5 and net.n_pipes == 8
    with pytest.raises(ValueError, match="source must be generated, csv or inline"):
        layout_from_config({"source": "shapefile"})


# ---------------------------------------------------------------- supply delay


def test_supply_delay_matches_a_hand_computed_two_pipe_network() -> None:
    cfg = {
        "source": "inline",
        "name": "two pipes",
        "substation": {"building": "multi_apartment", "scale": 1.0},
        "nodes": [{"name": "P"}, {"name": "A", "substation": True}, {"name": "B", "substation": True}],
        "pipes": [
            {"from": "B", "to": "A", "length": 200.0, "diameter": 0.1, "u_value": 0.2},  # listed backwards
            {"from": "P", "to": "A", "length": 100.0, "diameter": 0.2, "u_value": 0.3},
        ],
    }
    net = layout_from_config(cfg)
    assert edges(net) == [("P", "A"), ("A", "B")]
    # P->A: 983 * pi/4 * 0.2^2 * 100 = 3088.19 kg at 2 + 1 kg/s: 1029.40 s; A->B: 1544.09 kg at 1 kg/s: 1544.09 s
    delay = supply_delay_hours(net, torch.tensor([2.0, 1.0]))
    assert delay.tolist() == pytest.approx([1029.395 / 3600, (1029.395 + 1544.093) / 3600], rel=1e-5)
    assert delay.tolist() == pytest.approx([0.285943, 0.714858], rel=1e-5)
    # batched over leading dims; halving every flow doubles every delay
    batch = supply_delay_hours(net, torch.tensor([[[2.0, 1.0], [1.0, 0.5]]]))
    assert batch.shape == (1, 2, 2) and batch[0, 1].tolist() == pytest.approx((2 * delay).tolist())
    # a substation without flow still gets water through a pipe that carries the other one's flow
    assert supply_delay_hours(net, torch.tensor([0.0, 1.0])).tolist() == pytest.approx(
        [3088.186 / 3600, (3088.186 + 1544.093) / 3600], rel=1e-5
    )
    # nothing flows to B: its delay is infinite
    assert supply_delay_hours(net, torch.tensor([2.0, 0.0]))[1].item() == math.inf
    with pytest.raises(ValueError, match=">= 0"):
        supply_delay_hours(net, torch.tensor([2.0, -1.0]))


# ---------------------------------------------------------------- generator and the shipped networks


def test_the_generator_is_seeded() -> None:
    a, b = (generate_radial(seed=7, n_substations=25, design_flow=flow_per_scale) for _ in range(2))
    c = generate_radial(seed=8, n_substations=25, design_flow=flow_per_scale)
    for key in ("x", "y", "pipe_from", "pipe_to", "length", "diameter", "u_value"):
        assert torch.equal(getattr(a, key), getattr(b, key))
    assert a.nodes == b.nodes and a.substations == b.substations
    assert a.substations != c.substations and not torch.equal(a.length, c.length)


@pytest.mark.parametrize("seed, n", [(0, 20), (1, 30), (2, 40)])
def test_a_generated_network_is_radial_with_the_designed_delays(seed: int, n: int) -> None:
    net = generate_radial(seed=seed, n_substations=n, design_flow=flow_per_scale)
    assert net.n_substations == n and net.n_pipes == net.n_nodes - 1
    assert sorted(net.pipe_to.tolist()) == list(range(1, net.n_nodes))  # every node but the plant fed once
    assert bool((net.depth[1:] >= net.depth[:-1]).all()) and net.depth[0].item() == 1
    # every pipe's design velocity within the series' limit, and the next smaller size would exceed its own
    q = flow_per_scale(net.substations)
    velocity = net.pipe_flow(q) / (983.0 * math.pi / 4 * net.diameter**2)
    sizes = {z.inner_diameter: i for i, z in enumerate(PIPE_SERIES)}
    for v, d, m in zip(velocity.tolist(), net.diameter.tolist(), net.pipe_flow(q).tolist()):
        i = sizes[d]
        assert v <= PIPE_SERIES[i].velocity_limit
        if i > 0:
            smaller = PIPE_SERIES[i - 1]
            assert m / (983.0 * math.pi / 4 * smaller.inner_diameter**2) > smaller.velocity_limit
    design = supply_delay_hours(net, q).max().item()
    partial = supply_delay_hours(net, 0.35 * q).max().item()
    assert 0.5 <= design <= 1.0 and 1.5 <= partial <= 3.0
    subs = net.substations
    assert all(3.0 <= s.scale <= 12.0 and 0.8 <= s.envelope <= 1.6 and 1.0 <= s.oversize <= 1.6 for s in subs)
    assert all(1.25 <= s.radiator_exponent <= 1.35 and s.orientation in (0.0, 90.0, 270.0) for s in subs)
    assert sum(s.emitter == "radiator" for s in subs) > n / 2 and sum(s.orientation == 0.0 for s in subs) > n / 2
    floors = [s.envelope for s in subs if s.emitter == "floor"]
    assert all(e < 0.8 + 0.4 * 0.8 + 1e-9 for e in floors)  # floor heating only in the newer (tighter) blocks


def test_the_shipped_networks_load() -> None:
    from torchdh.district.model import Design, design_flows

    shipped = {p.stem: OmegaConf.load(p) for p in sorted((CONF_DIR / "network").glob("*.yaml"))}
    assert set(shipped) == {"default", "large", "small"}
    sized = {}
    for key in ("default", "large"):
        design = Design(**shipped[key]["design"])
        sized[key] = layout_from_config(shipped[key]["layout"], design_flow=lambda s, d=design: design_flows(s, d))
    default, large = sized["default"], sized["large"]
    assert default.n_substations == 30 and large.n_substations == 120
    design = Design(**shipped["default"]["design"])
    q = design_flows(default.substations, design)  # the buildings' design loads size the pipes
    assert 0.6 <= supply_delay_hours(default, q).max().item() <= 0.9
    assert layout_from_config(shipped["small"]["layout"]).n_substations == 3
    with pytest.raises(ValueError, match="pass design_flow"):
        layout_from_config(shipped["default"]["layout"])
    doubled = layout_from_config(shipped["default"]["layout"], design_flow=lambda s: 2 * design_flows(s, design))
    assert bool((doubled.diameter >= default.diameter).all()) and bool((doubled.diameter > default.diameter).any())
