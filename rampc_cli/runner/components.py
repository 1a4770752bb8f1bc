"""The parts of one run, built from its scenario: plant, controller, backend (in the noise)."""

from __future__ import annotations

from dataclasses import dataclass

from rampc_cli.interfaces import Backend, Controller, Plant
from rampc_cli.scenario import Scenario


@dataclass
class Components:
    plant: Plant | None  # None only for a loop driven by stand-ins (never monitored)
    controller: Controller
    backend: Backend


def build(scn: Scenario, plant=None) -> Components:
    """The plant, controller and backend of a scenario; nothing random is drawn yet (every
    random source is seeded by ``reset(seed)``, see :func:`rampc_cli.runner.closed_loop`)."""
    from rampc_cli.backends.disturbances import plant_disturbance
    from rampc_cli.backends.noisy import NoisyBackend

    plant = plant or scn.plant.build()
    noise, n = scn.noise, plant.n  # reseeded by backend.reset(seed) (NoisyBackend)
    backend = NoisyBackend(scn.backend.build(plant, plant_disturbance(scn.disturbance, plant),
                                             scn.plant.x0), lambda rng: noise.build(n, rng))
    controller = scn.controller.build(plant)
    return Components(plant, controller, backend)
