"""The ``cairn`` command line's dispatcher.

The packages it runs are ``scenarios``, ``library``, ``planner`` and ``controller``.
"""
