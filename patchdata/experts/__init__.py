"""Experts that finish a task from wherever the plan failed (DESIGN section 6)."""

from patchdata.experts.dart import DartNoise
from patchdata.experts.scripted import ExpertConfig, ScriptedInsertionExpert

__all__ = ["DartNoise", "ExpertConfig", "ScriptedInsertionExpert"]
