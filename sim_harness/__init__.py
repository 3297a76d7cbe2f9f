"""Simulator harness: the CARLA replacement that plays the world, the LiDARs and the attacker.

Pure parts (no Zenoh): :mod:`sim_harness.scenario` (YAML loader), :mod:`sim_harness.world`,
:mod:`sim_harness.lidar`, :mod:`sim_harness.attacker`, :mod:`sim_harness.truth`,
:mod:`sim_harness.engine` (``Simulation``) and :mod:`sim_harness.record`. The Zenoh shell is
:mod:`sim_harness.process`.
"""
