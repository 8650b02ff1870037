"""The car's physics: parameters, the 7-DOF model, the integrator, roads, the stepping plant, recorded runs."""
