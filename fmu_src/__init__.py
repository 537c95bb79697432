"""C sources, no Python: importable as ``cosim.data.fmu_src`` (see ``pyproject.toml``), so that
``importlib.resources`` finds these files in the wheel and in an editable install alike."""
