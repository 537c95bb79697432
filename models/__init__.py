"""Data, no code: importable as ``cosim.data.models`` (see ``pyproject.toml``), so that
``importlib.resources`` finds these files in the wheel and in an editable install alike."""
