"""Fixtures of the sweep tests."""

import pytest
from sweeps_testkit import study_text


@pytest.fixture
def tiny_study(tmp_path):
    p = tmp_path / "tiny.toml"
    p.write_text(study_text())
    return p


@pytest.fixture(scope="session")
def tiny_reference(tmp_path_factory):
    """The tiny study run in this process (the reference the executors must equal)."""
    import urbannav

    d = tmp_path_factory.mktemp("ref")
    p = d / "tiny.toml"
    p.write_text(study_text())
    return urbannav.sweep(p, out_dir=d / "out")
