"""Exports of run folders to other tools' formats: MCAP for Foxglove and ROS 2 tools (:mod:`sil.export.mcap`)."""
