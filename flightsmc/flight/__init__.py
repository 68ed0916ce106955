"""JSBSim front end: aircraft catalogue, flight points, trim, linearisation, closed loop."""
