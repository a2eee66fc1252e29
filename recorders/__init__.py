"""Recording sessions (the paper's Algorithm 1) into MCAP and LeRobot datasets.

Usage::

    from recorders.config import RecorderConfig
    from recorders.record import record_session
    record_session(Path("datasets/demo"), RecorderConfig(episodes=4))
"""
