"""One tiny reproduction (``urbannav reproduce --scale tiny``, through the CLI) shared by the
report tests: the folder test, the resume and bad-input tests, the executor test and the
browser test of report.html read it (copies where they change it)."""

from pathlib import Path

import pytest

from urbannav.cli.main import main


@pytest.fixture(scope="session")
def tiny_reproduction(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("reproduce") / "tiny"
    with pytest.raises(SystemExit) as ex:
        main(["reproduce", "--scale", "tiny", "-o", str(out)])
    assert ex.value.code == 0
    return out
