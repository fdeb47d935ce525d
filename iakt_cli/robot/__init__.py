"""The simulated KUKA LWR4+ workcell: MJCF model, kinematics helpers and F/T sensor processing."""
