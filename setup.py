"""Packages for setuptools (the metadata is in pyproject.toml).

The shipped configs stay at the top of the repository (`configs/`) and go into the wheel as the
package data `workbench/configs/**.toml`, where `workbench.resources.CONFIG_DIR` finds them with
importlib.resources (a source checkout falls back to the repository's `configs/`). pyproject's
`[tool.setuptools]` tables cannot map a directory outside the packages next to a `find`, so
this file does it.
"""

from setuptools import find_namespace_packages, find_packages, setup

configs = [
    "workbench." + name
    for name in find_namespace_packages(include=["configs", "configs.*"])
    if "__pycache__" not in name
]
setup(
    packages=find_packages(include=["workbench*", "drivers*"]) + configs,
    package_dir={name: name.removeprefix("workbench.").replace(".", "/") for name in configs},
    package_data={
        "workbench": ["py.typed"],
        "drivers": ["py.typed"],
        **{name: ["*.toml"] for name in configs},
    },
)
