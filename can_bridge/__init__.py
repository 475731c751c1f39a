"""SocketCAN bridge: encoder frames into the odometry estimator, HIL, recording and replay.

Frame layouts live in DBC files (``dbc/``, read with cantools); which message and
signal carries which wheel is said by a small TOML mapping file (``maps/``), so a
third-party DBC feeds the same estimator. Buses, notifiers and log files are
python-can's.
"""
