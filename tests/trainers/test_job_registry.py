"""The training-job registry: one entry per job, its config class the Jobs field's, the
command line's choices taken from it."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import pytest

from trainers.jobs import ALL, JOBS, Jobs, job_names, run_job
from trainers.sessions import DataError


def test_every_job_has_its_config_in_jobs():
    by_field = {f.name: f for f in dataclasses.fields(Jobs)}
    assert [spec.field for spec in JOBS.values()] == list(by_field)
    for name, spec in JOBS.items():
        assert spec.name == name and spec.summary and callable(spec.fit)
        assert isinstance(getattr(Jobs(), spec.field), spec.config)
        assert spec.config.from_dict(spec.config().to_dict()) == spec.config()


def test_the_names_are_the_ones_sessions_and_scripts_use():
    assert job_names() == ("failure-map", "vae", "skill", "initiation", "dmp", "imitation", ALL)


def test_with_seed_reaches_every_job():
    jobs = Jobs().with_seed(7)
    assert all(getattr(jobs, spec.field).seed == 7 for spec in JOBS.values())


def test_an_unknown_job_is_a_data_error():
    with pytest.raises(DataError, match="unknown job 'svm'; one of failure-map, vae, skill, initiation, dmp, imitation, all"):
        run_job("svm", [], Jobs())


def test_train_help_and_choices_come_from_the_registry():
    from patchdata.cli import build_parser

    action = next(a for a in build_parser()._subparsers._group_actions[0].choices["train"]._actions if a.dest == "job")
    assert tuple(action.choices) == job_names()
    out = subprocess.run([sys.executable, "-m", "patchdata", "train", "--help"], capture_output=True, text=True, timeout=120, check=True).stdout
    for name in job_names():
        assert f"\n  {name} " in out, name
