"""The simulator: trajectories, sensor errors, device bytes, PPS and host clock, ptys, MCAP."""
