"""The package list, derived from the tree (metadata is in pyproject.toml).

``newton_branch/`` and its subpackages install as themselves; ``adapters/`` installs as
``newton_branch.adapters`` and ``scenes/`` as ``newton_branch.scenes`` (the top level of docs/design.md).
A folder with an ``__init__.py`` under any of them is a package of the wheel: none is listed by hand.
"""

from setuptools import find_packages, setup

MAPPED = {"adapters": "newton_branch.adapters", "scenes": "newton_branch.scenes"}


def packages() -> list[str]:
    out = find_packages(include=["newton_branch", "newton_branch.*"])
    for folder, name in MAPPED.items():
        out += [name + p[len(folder):] for p in find_packages(include=[folder, f"{folder}.*"])]
    return sorted(out)


setup(packages=packages(), package_dir={name: folder for folder, name in MAPPED.items()})
