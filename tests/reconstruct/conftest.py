"""Fixtures of the reconstruction tests."""

import pytest


@pytest.fixture(scope="session")
def tiny_ds(tiny_dataset):
    from meshtwin.data import read_scenario

    return read_scenario(tiny_dataset)
