"""The data the package ships and how its TOML files are read.

- :mod:`cosim.data.tomlfile` — one reader for parameter files, scenarios and sweep specs,
  with one-line errors naming the file.
"""
