"""Maps the top-level source folders onto the one import package ``carlatune``.

The repository keeps ``drivers/`` and ``profiles/`` at the top, as the product's owner
asked, but a bare top-level ``drivers`` package in site-packages would collide with other
projects. setuptools' ``package_dir`` installs them as ``carlatune.drivers`` and
``carlatune.profiles``, in wheels and in editable installs alike. ``find_packages`` cannot
rename while it searches, so the package list is built here, once, from the folders.
"""

from setuptools import find_packages, setup

MAPPED = {"carlatune.drivers": "drivers", "carlatune.profiles": "profiles"}

packages = [p for p in find_packages(include=["carlatune", "carlatune.*"])]
package_dir = {"carlatune": "carlatune"}
for name, folder in MAPPED.items():
    packages.append(name)
    package_dir[name] = folder
    for sub in find_packages(where=folder):
        packages.append(f"{name}.{sub}")
        package_dir[f"{name}.{sub}"] = f"{folder}/{sub.replace('.', '/')}"

setup(packages=packages, package_dir=package_dir)
