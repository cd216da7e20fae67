"""The presets as package data: this folder installs as ``vgtraj.conf`` (see pyproject.toml's package-dir).

Look presets up with ``vgtraj.presets``; nothing here is imported as code.
"""
