"""Subcommands of the ``onnverify`` CLI, one module each (see :mod:`onnverify.cli`)."""
