"""The composition root: the `workbench` command line and the wiring it does.

`cli` (the entry point), `commands/` (one module per subcommand), `config` (which robot TOML),
`root` (`build_map(url)`: a source opened by URL, mapped), `rig` (``--robot`` and the default
robot), `cloudmap` (`map --input CLOUD`), `live` (the Foxglove live view), `kernels` (compile
before a timed run). Nothing outside this package imports it (tests/test_architecture.py).
"""
