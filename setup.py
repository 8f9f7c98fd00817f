"""Packaging beyond pyproject.toml: the carried ``data/`` and ``web/`` go into the wheel.

An installed wheel has them as ``cloudnav/data`` and ``cloudnav/web`` (found by
:mod:`app.resources`), so ``cloudnav up`` and the pages work without the checkout.
"""

from setuptools import find_namespace_packages, find_packages, setup

CODE = ["app", "workers", "protocol", "agents", "sim", "cloudnav"]
CARRIED = {"cloudnav.data": "data", "cloudnav.web": "web"}  # package in the wheel -> folder here

carried = [
    f"{pkg}.{sub}" if sub else pkg
    for pkg, folder in CARRIED.items()
    for sub in ["", *find_namespace_packages(where=folder)]
]

setup(
    packages=[*find_packages(include=[p for name in CODE for p in (name, f"{name}.*")]), *carried],
    package_dir=CARRIED,
    package_data={pkg: ["*"] for pkg in carried},
)
