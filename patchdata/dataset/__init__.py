"""The session data contract and its readers and writers (docs/data-format.md).

MCAP episode files (:mod:`patchdata.dataset.mcap_episode`), the session layout, manifest,
LeRobot dataset and transition table (:mod:`patchdata.dataset.session`), and the topics,
JSON schemas and LeRobot features (:mod:`patchdata.dataset.schema`).
"""
