"""Simulation tools: teleoperated walks over a map (:mod:`semloc.sim.walk`),
event-level synthetic detector output (:mod:`semloc.sim.events`) and rendered
RGB-D recordings (:mod:`semloc.sim.render`, :mod:`semloc.sim.record`)."""
