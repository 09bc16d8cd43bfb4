"""Relabelled design graphs: a leg and a wheel of a sample trade ports in the networks' view.

Why: the three training designs are left-right symmetric and the held-out ones are not, so a port-aware network
never meets, in training, a composition whose left side differs from its right; its body then reads the held-out
designs' limb messages as a combination it was never trained on (docs/results.md, Sessions 42-44). Relabelling
gives the policy those views during policy optimisation while the model and the reward keep the true design: a
sample's leg at port ``a`` and wheel at port ``b`` are run by the policy as if the leg sat at ``b`` and the wheel
at ``a`` (their messages use each other's slots), so the networks must produce a working gait for compositions
they would otherwise only meet at test time, driving the physics of the design that really is there.

Only ``limb_port`` changes: rows, edges and every index the state, action and reward code use stay those of the
true design, so a relabelled graph is a drop-in for the policy's observation and nothing else.
"""

from __future__ import annotations

import dataclasses

import torch

from modbot.learn.graph import GraphBatch


def swap_leg_and_wheel_ports(graph: GraphBatch, fraction: float,
                             generator: torch.Generator | None = None) -> GraphBatch:
    """``graph`` with, in a random ``fraction`` of its samples, one random leg and one random wheel trading ports.

    Samples of designs without both a leg and a wheel are never relabelled. Returns ``graph`` itself when nothing
    is relabelled (``fraction`` 0 or no design has both types)."""
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"port swap fraction must be in [0, 1], got {fraction}")
    if fraction == 0.0:
        return graph
    leg_port, wheel_port = graph.limb_port["leg"].clone(), graph.limb_port["wheel"].clone()
    swapped = False
    for d, g in enumerate(graph.graphs):
        legs, wheels, b = g.count("leg"), g.count("wheel"), graph.sizes[d]
        if legs == 0 or wheels == 0 or b == 0:
            continue
        chosen = torch.nonzero(torch.rand(b, generator=generator) < fraction).squeeze(1)
        if chosen.numel() == 0:
            continue
        leg_rows = graph.offsets["leg"][d] + chosen * legs + torch.randint(legs, (chosen.numel(),),
                                                                            generator=generator)
        wheel_rows = graph.offsets["wheel"][d] + chosen * wheels + torch.randint(wheels, (chosen.numel(),),
                                                                                  generator=generator)
        leg_rows, wheel_rows = leg_rows.to(leg_port.device), wheel_rows.to(wheel_port.device)
        leg_port[leg_rows], wheel_port[wheel_rows] = wheel_port[wheel_rows], leg_port[leg_rows]
        swapped = True
    if not swapped:
        return graph
    return dataclasses.replace(graph, limb_port={**graph.limb_port, "leg": leg_port, "wheel": wheel_port})
