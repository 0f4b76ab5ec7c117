"""The shared vocabulary of every layer: the Kinect v2 joints (``joints``), ``Recording``,
quaternions and the orientations derived from positions. Plain data and small functions;
nothing here imports the rest of the project (bar its errors)."""
