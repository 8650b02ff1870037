"""sim_plant: the 7-DOF full vehicle with modified Bouc-Wen MR dampers, and its CAN node."""
