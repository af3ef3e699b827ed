"""Shared fixtures: the shipped configuration and the arm model built from it."""

import pytest

from kiro_hydraulic.config import load_config
from kiro_hydraulic.model.arm import KiroArm


@pytest.fixture(scope="session")
def cfg():
    return load_config()


@pytest.fixture(scope="session")
def arm(cfg):
    return KiroArm.from_config(cfg)
