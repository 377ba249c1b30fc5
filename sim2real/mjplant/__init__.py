"""The second hardware plant: a "real" arm built with MuJoCo directly.

It shares no code with the diagnosis (`sim2real.effects`, `sim2real.diagnose`) or with the first
proxy (`sim2real.proxy`), and it does not go through physics_bridge's model reader or engine
adapters: the URDF is compiled by MuJoCo's own importer, so a reader bug in physics_bridge shows
up as a gap instead of hiding on both sides. Effects are built the way hardware has them:
explicit torques (friction, delay, saturation), hidden bodies (payload, wrong link mass), hidden
rotor joints coupled to the links by springs or dead-band springs (elasticity, backlash) and
sensor models (offset, play in the measurement). The controller is PD plus gravity compensation
closed on the measured signals: a noisy, quantised encoder and a filtered finite-difference
velocity; the log records the commanded torque.

Entry point: `run_plant(urdf, planted, settings, seed, out)` -> the path of a CSV log.
"""

from .plant import Planted, PlantSettings, PlantUnstable, run_plant

__all__ = ["Planted", "PlantSettings", "PlantUnstable", "run_plant"]
