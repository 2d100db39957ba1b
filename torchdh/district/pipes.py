"""Plug flow in the supply and return pipes of a radial network, and its hydraulics; batched over rows.

Transport (the node method of the Modelica IBPSA ``PlugFlowPipe``; Denarie et al., Energy 166, 2019):
a pipe is described in its inlet's cumulative mass coordinate s (kg that entered since a reference).
Each pipe keeps the history of s and of F(s) = int T_in ds at the sub-step boundaries of the last
``buffer_hours``; the water that leaves during a sub-step is the mass window [s0 - M, s1 - M] (M the
water mass the pipe holds), so its mean temperature before losses is exactly
(F(s1 - M) - F(s0 - M)) / (s1 - s0) for inlet temperatures held over each sub-step, whatever the
flow did meanwhile. A parcel that spent tau s in the pipe leaves at
T_g + (T - T_g) exp(-tau U / (rho cp A)) (U W/(m K), A the inner cross-section), tau taken at the
window's middle. The heat a parcel lost is booked when it leaves; the stored heat is the content
at its inlet temperatures, cp (F(s) - F(s - M)), so that produced = delivered + lost + stored change.

Flows are held over the hour (the valves act hourly); a whole hour's sub-steps are computed at once,
level by level down the tree (supply) and up it (return, mass-weighted mixing at the nodes): a Python
loop over the tree's depth, never over pipes, rows or sub-steps.

Hydraulics: Darcy-Weisbach with the Swamee-Jain friction factor (64/Re when laminar), the same
pressure drop in the supply and the return pipe; the pump lifts the worst path plus the pressure
difference a substation needs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from torchdh.constants import STEP_SECONDS, WATER_CP, WATER_DENSITY

__all__ = ["WATER_VISCOSITY", "PipeNetwork", "friction_factor"]

#: Pa s, dynamic viscosity of water at about 60 C.
WATER_VISCOSITY = 4.67e-4


def friction_factor(reynolds: torch.Tensor, relative_roughness: torch.Tensor) -> torch.Tensor:
    """Darcy friction factor: 64/Re below Re = 2,300, Swamee-Jain above (the larger of the two between)."""
    re = reynolds.clamp_min(1.0)
    turbulent = 0.25 / torch.log10(relative_roughness / 3.7 + 5.74 / re**0.9) ** 2
    laminar = 64.0 / re
    return torch.where(re < 2300.0, laminar, torch.maximum(turbulent, 64.0 / 2300.0 * torch.ones_like(re)))


@dataclass
class PipeHour:
    """One hour of one side (supply or return) of every pipe: per sub-step values [B, P, n]."""

    inlet: torch.Tensor  # C
    outlet: torch.Tensor  # C
    lost: torch.Tensor  # J lost to the ground by the water that left in each sub-step


class PipeNetwork:
    """The pipes of a radial network (supply and return, one of each per trench), plug flow, batched.

    Args:
        pipe_from, pipe_to: [P] long, upstream and downstream node of each pipe (node 0 the plant).
        length, diameter, u_value: [P] m, m, W/(m K) (one pipe; the supply and return pipe alike).
        depth: [P] long, pipes between the plant and each pipe's end (1 for the pipes leaving the plant).
        n_nodes: number of nodes.
        substeps: sub-steps per hour.
        buffer_hours: how much inlet history each pipe keeps (h); water older than that is taken as the
            oldest water kept (choose it above the longest residence time at the lowest flow).
        roughness: m, pipe wall roughness.
    """

    def __init__(
        self,
        pipe_from: torch.Tensor,
        pipe_to: torch.Tensor,
        length: torch.Tensor,
        diameter: torch.Tensor,
        u_value: torch.Tensor,
        depth: torch.Tensor,
        n_nodes: int,
        *,
        substeps: int = 6,
        buffer_hours: float = 48.0,
        roughness: float = 1e-4,
    ) -> None:
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        self.pipe_from = pipe_from.long()
        self.pipe_to = pipe_to.long()
        self.n_pipes = int(pipe_from.numel())
        self.n_nodes = int(n_nodes)
        self.length = length.double()
        self.diameter = diameter.double()
        area = math.pi / 4.0 * self.diameter**2
        self.area = area
        self.water_mass = WATER_DENSITY * area * self.length  # [P] kg
        self.decay = u_value.double() / (WATER_DENSITY * WATER_CP * area)  # [P] 1/s
        #: kg, the narrowest mass window averaged (a still pipe's outflow: the parcel at its outlet)
        self.min_window = 1e-9 * float(self.water_mass.max()) + 1e-9
        self.relative_roughness = roughness / self.diameter
        self.substeps = int(substeps)
        self.dt = STEP_SECONDS / self.substeps
        self.slots = max(2, int(math.ceil(buffer_hours * self.substeps)))
        self.pipe_depth = depth.long()  # [P], 1 for the pipes leaving the plant
        deepest = int(self.pipe_depth.max())
        self.levels = [torch.nonzero(self.pipe_depth == d).squeeze(-1) for d in range(1, deepest + 1)]

    def to(self, device: torch.device | str) -> PipeNetwork:
        """The pipes' constants on ``device`` (in place; returns self)."""
        for key in ("pipe_from", "pipe_to", "length", "diameter", "area", "water_mass", "decay", "relative_roughness"):
            setattr(self, key, getattr(self, key).to(device))
        self.pipe_depth = self.pipe_depth.to(device)
        self.levels = [level.to(device) for level in self.levels]
        return self

    # ------------------------------------------------------------------ state
    def initial_history(self, batch: int, supply_temp: torch.Tensor, return_temp: torch.Tensor, flow: torch.Tensor):
        """History [B, 2P, slots] (s, F) of pipes that carried ``flow`` [B, P] kg/s at constant temperatures
        (supply [B, P] C in the supply pipes, return [B, P] C in the return pipes) for ``buffer_hours``."""
        steps = torch.arange(self.slots, dtype=torch.float64, device=flow.device)
        mass = (torch.cat([flow, flow], 1).double() * self.dt)[..., None] * steps  # [B, 2P, K]
        temp = torch.cat([supply_temp, return_temp], 1).double()[..., None]
        return mass, mass * temp

    def stored_heat(self, s: torch.Tensor, f: torch.Tensor) -> torch.Tensor:
        """Heat the pipes' water holds at its inlet temperatures, J [B] (relative to 0 C)."""
        mass = torch.cat([self.water_mass, self.water_mass])
        now_s, now_f = s[..., -1], f[..., -1]
        before = _interp((now_s - mass)[..., None], s, f)[..., 0]
        return WATER_CP * (now_f - before).sum(-1)

    # ------------------------------------------------------------------ hydraulics
    def pipe_flows(self, substation_flow: torch.Tensor, path: torch.Tensor) -> torch.Tensor:
        """Each pipe's flow [B, P] kg/s: the sum of the flows of the substations downstream (path [S, P])."""
        return substation_flow @ path

    def pressure_drop(self, pipe_flow: torch.Tensor) -> torch.Tensor:
        """Darcy-Weisbach pressure drop of one pipe (supply or return), [B, P] Pa."""
        velocity = pipe_flow / (WATER_DENSITY * self.area)
        reynolds = WATER_DENSITY * velocity.abs() * self.diameter / WATER_VISCOSITY
        f = friction_factor(reynolds, self.relative_roughness.expand_as(reynolds))
        return f * self.length / self.diameter * WATER_DENSITY * velocity * velocity.abs() / 2.0

    # ------------------------------------------------------------------ transport
    def supply_hour(
        self, s: torch.Tensor, f: torch.Tensor, plant_temp: torch.Tensor, flow: torch.Tensor, ground: torch.Tensor
    ) -> tuple[torch.Tensor, PipeHour]:
        """The supply side over one hour: node temperatures [B, n_nodes, n] (node 0 = ``plant_temp`` [B] C, held)
        and the pipes' hour; ``s``, ``f`` the supply half of the history, advanced in place."""
        batch, n = plant_temp.shape[0], self.substeps
        node = plant_temp.double()[:, None, None].expand(batch, self.n_nodes, n).clone()
        inlet = torch.empty(batch, self.n_pipes, n, dtype=torch.float64, device=node.device)
        outlet, lost = torch.empty_like(inlet), torch.empty_like(inlet)
        for level in self.levels:
            inlet[:, level] = node[:, self.pipe_from[level]]
            out, loss = self._advance(s, f, level, inlet[:, level], flow[:, level], ground)
            outlet[:, level], lost[:, level] = out, loss
            node[:, self.pipe_to[level]] = out
        return node, PipeHour(inlet, outlet, lost)

    def return_hour(
        self,
        s: torch.Tensor,
        f: torch.Tensor,
        node_inflow: torch.Tensor,
        node_heat: torch.Tensor,
        flow: torch.Tensor,
        ground: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor, PipeHour]:
        """The return side over one hour, up the tree, mixing by mass at the nodes.

        ``node_inflow`` [B, n_nodes] kg/s and ``node_heat`` [B, n_nodes, n] W/cp (flow x temperature) enter the
        return at each node (the substations' returns). Returns the plant's return temperature [B, n], its
        flow [B] and the pipes' hour (its ``inlet`` the mixed return at each pipe's downstream node); ``s``, ``f``
        the return half of the history, advanced in place.
        """
        batch, n = node_heat.shape[0], self.substeps
        mass = node_inflow.double().clone()
        heat = node_heat.double().clone()
        inlet = torch.empty(batch, self.n_pipes, n, dtype=torch.float64, device=heat.device)
        outlet, lost = torch.empty_like(inlet), torch.empty_like(inlet)
        for level in reversed(self.levels):
            at = self.pipe_to[level]
            mixed = heat[:, at] / mass[:, at, None].clamp_min(1e-12)
            into = mixed.where(mass[:, at, None] > 0, ground[:, None, None])
            inlet[:, level] = into
            out, loss = self._advance(s, f, level, into, flow[:, level], ground)
            outlet[:, level], lost[:, level] = out, loss
            up = self.pipe_from[level]
            mass.index_add_(1, up, flow[:, level])
            heat.index_add_(1, up, out * flow[:, level, None])
        plant_flow = mass[:, 0]
        plant_return = heat[:, 0] / plant_flow[:, None].clamp_min(1e-12)
        return plant_return, plant_flow, PipeHour(inlet, outlet, lost)

    def _advance(
        self,
        s: torch.Tensor,
        f: torch.Tensor,
        pipes: torch.Tensor,
        inlet: torch.Tensor,
        flow: torch.Tensor,
        ground: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Outlet temperatures [B, p, n] and heat lost (J) of ``pipes`` over the hour's sub-steps, with inlet
        temperatures [B, p, n] and flows [B, p]; their history rows of ``s``, ``f`` [B, P, K] move on an hour."""
        n, dt, k = self.substeps, self.dt, self.slots
        hist_s, hist_f = s[:, pipes], f[:, pipes]
        step_mass = (flow.double() * dt)[..., None]  # [B, p, 1] kg per sub-step
        steps = torch.arange(k + n, dtype=torch.float64, device=s.device)
        new_s = hist_s[..., -1:] + step_mass * steps[1 : n + 1]
        new_f = hist_f[..., -1:] + torch.cumsum(inlet * step_mass, -1)
        table_s, table_f = torch.cat([hist_s, new_s], -1), torch.cat([hist_f, new_f], -1)
        start = new_s - step_mass - self.water_mass[pipes][:, None]  # [B, p, n]: the leaving window's start
        width = step_mass.clamp_min(self.min_window).expand_as(start)
        lo = start.clamp(min=table_s[..., :1])
        hi = (start + width).clamp(min=table_s[..., :1] + width)
        mean = (_interp(hi, table_s, table_f) - _interp(lo, table_s, table_f)) / (hi - lo)
        slot = _interp(lo + width / 2, table_s, steps.expand_as(table_s))
        age = ((k - 0.5 + steps[:n]) - slot) * dt  # s, the middle parcel's
        out = ground[:, None, None] + (mean - ground[:, None, None]) * torch.exp(-self.decay[pipes][:, None] * age)
        lost = step_mass * WATER_CP * (mean - out)
        keep_s, keep_f = table_s[..., n:], table_f[..., n:]
        s[:, pipes] = keep_s - keep_s[..., :1]
        f[:, pipes] = keep_f - keep_f[..., :1]
        return out, lost


def _interp(x: torch.Tensor, xp: torch.Tensor, fp: torch.Tensor) -> torch.Tensor:
    """Piecewise-linear interpolation of fp(xp) at x along the last dim (xp non-decreasing), clamped to its ends."""
    last = xp.shape[-1] - 1
    idx = torch.searchsorted(xp.contiguous(), x.contiguous()).clamp(1, last)
    x0, x1 = xp.gather(-1, idx - 1), xp.gather(-1, idx)
    y0, y1 = fp.gather(-1, idx - 1), fp.gather(-1, idx)
    w = ((x - x0) / (x1 - x0).clamp_min(1e-12)).clamp(0.0, 1.0)
    return y0 + w * (y1 - y0)
