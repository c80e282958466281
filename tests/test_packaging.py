"""What `pip install .` (not editable) installs: every subpackage of robotsim, so nothing works only from a checkout."""

import tomllib

from conftest import ROOT


def test_every_subpackage_is_listed_for_setuptools():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(path.parent.relative_to(ROOT).parts) for path in (ROOT / "robotsim").rglob("__init__.py")}
    assert found - listed == set()
    assert "robotsim.worlds" in listed  # the shipped worlds, from worlds/ (package-dir)
