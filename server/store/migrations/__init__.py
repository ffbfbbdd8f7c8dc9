"""Alembic migrations of the teachd schema, shipped in the package (run them with ``teachd migrate``)."""
