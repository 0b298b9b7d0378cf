"""Vehicle models and their surroundings, shared by the offline loop and apf-sim:
the identified AR Drone 2.0 model (``ardrone``), a rigid-body multirotor
(``rigidbody``), the wind (``wind``), the simulated vehicle's onboard velocity
autopilot (``onboard``) and the simulated vehicle's parameter table
(``simparams``)."""
